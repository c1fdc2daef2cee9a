"""The controller kinds: the parameter class of each, and the factory that builds one.

A controller YAML names its kind with ``kind:`` (``gvac`` when absent): ``gvac``
(``params.ControllerParams``), ``pid`` (``baselines.PidParams``), ``geometric``
(``baselines.GeometricParams``). Every kind has ``update(state, ref) → (Command,
ControllerStatus)`` and ``reset()``.
"""
from __future__ import annotations

from .baselines import GeometricController, GeometricParams, PidController, PidParams
from .controller import QuadrotorController
from .params import ControllerParams, VehicleModel

KINDS = {"gvac": ControllerParams, "pid": PidParams, "geometric": GeometricParams}
AnyControllerParams = ControllerParams | PidParams | GeometricParams
_BUILDERS = {ControllerParams: QuadrotorController, PidParams: PidController,
             GeometricParams: GeometricController}


def make_controller(params, model: VehicleModel, output: str = "torque"):
    try:
        cls = _BUILDERS[type(params)]
    except KeyError:
        raise TypeError(f"not a controller's parameters: {type(params).__name__}") from None
    return cls(params, model, output)
