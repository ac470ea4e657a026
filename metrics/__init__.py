"""The metric catalog, compiled metrics and curvature certificates (``metricwrap.metrics``)."""

from .catalog import CATALOG, MetricDef, get
from .curvature import CAVEAT, Certificate, certify
from .metric import ComponentError, Metric

__all__ = [
    "CATALOG",
    "CAVEAT",
    "Certificate",
    "ComponentError",
    "Metric",
    "MetricDef",
    "certify",
    "get",
]
