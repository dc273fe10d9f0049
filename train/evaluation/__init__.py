"""Classical pipelines and the metrics every evaluation uses (numpy only, never torch): the baselines of
``imuedge baselines``, the attitude/position metrics, the scores the deploy gate compares with, report tables
and plots."""
