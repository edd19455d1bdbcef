"""Pictures: the arm in 3-D, plots of simulated runs, animations (matplotlib, Agg backend)."""
