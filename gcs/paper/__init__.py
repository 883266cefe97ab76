"""The paper's reproduction: the claims of section VI, the runs that test them, the sweeps, the rendering."""
