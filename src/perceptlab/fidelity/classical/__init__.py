"""Paper 003, notebook 01: the classical LBP/BRISK/Harris features and regressors."""
