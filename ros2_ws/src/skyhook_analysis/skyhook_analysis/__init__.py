"""Analysis of the skyhook rig: offline numerics, live estimators, reports and the analysis node."""
