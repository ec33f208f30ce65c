"""Analysis of recorded FollowMe flights (``followme analyze``).

* :func:`load_flight` — a bag → synchronised tracks (:class:`FlightTracks`);
* :func:`analyze_bag` / :func:`analyze_tracks` — the paper's σ and ε (through
  followme_core.metrics, so the numbers are the engines'), nearest neighbour, collisions,
  Coordinates loss, follower lag, flight time and distance → :class:`Analysis` whose
  ``summary`` is the stable JSON document (:mod:`.schema`, docs/analysis.md);
* :func:`~.report.table` / :func:`~.report.compare_table` — text in the paper's Table 1 layout;
* :func:`~.plots.write_plots` — PNG figures.
"""
from .compute import Analysis, analyze_bag, analyze_tracks, follower_lag
from .loader import AnalysisError, FlightTracks, load_flight
from .schema import SCHEMA_VERSION, validate

__all__ = ["Analysis", "AnalysisError", "FlightTracks", "SCHEMA_VERSION", "analyze_bag", "analyze_tracks",
           "follower_lag", "load_flight", "validate"]
