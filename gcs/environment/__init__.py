"""The live world of a flight: targets and obstacles tracked from what the links hear (issue 18). Pure numpy."""
