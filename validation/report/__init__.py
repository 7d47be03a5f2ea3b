"""Reports: a run's and a campaign's figures and tables as self-contained HTML."""
