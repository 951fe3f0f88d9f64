"""The numpy-only geometry core: homogeneous helpers, epipolar residuals, estimators of F."""
