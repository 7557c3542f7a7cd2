"""The simulated assembly cell: model composition, scenarios, sensing and noise."""
