"""Recording, analysis and figures of slosh runs, and the offline Monte Carlo study."""
