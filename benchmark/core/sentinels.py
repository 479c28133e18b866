"""The one sentinel value of configs and tables."""

__all__ = ["ALL"]

# ``n_train=all``: every training frame of the split; ``view``/``keypoint`` = all in a long table: the row that
# aggregates every view or keypoint
ALL = "all"
