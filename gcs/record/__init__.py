"""What a flight leaves behind: metrics from fleet samples and the paper's figures from metrics."""
