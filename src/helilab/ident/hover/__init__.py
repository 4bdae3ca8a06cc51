"""Hover-model identification of a small unmanned helicopter (seed 001).

Workflow: :func:`read_flight_record` (data contract) -> :func:`preprocess` (zero-phase
moving average (25), trim removal, identification/validation split) -> :func:`identify`
(cost (18) on short segments with least-squares initial states, optimiser ``cga``,
``cga-random``, ``tga``, ``pem`` or ``de`` within an evaluation budget) ->
:func:`write_report`. :mod:`.synth` synthesises flight records; :mod:`.compare` runs the
fair comparison study.
"""

from helilab.ident.hover.data import FlightRecord, read_flight_record, write_flight_record
from helilab.ident.hover.optim import OptimResult, methods, optimise
from helilab.ident.hover.preprocessing import Prepared, moving_average_filtfilt, preprocess
from helilab.ident.hover.problem import HoverProblem, make_problem
from helilab.ident.hover.report import write_report
from helilab.ident.hover.workflow import HoverIdentification, Settings, identify

__all__ = ["FlightRecord", "HoverIdentification", "HoverProblem", "OptimResult", "Prepared",
           "Settings", "identify", "make_problem", "methods", "moving_average_filtfilt",
           "optimise", "preprocess", "read_flight_record", "write_flight_record",
           "write_report"]
