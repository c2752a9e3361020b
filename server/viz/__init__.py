"""The 3-D view: scene updates built next to a trial, drawn by one viser server per live trial."""
