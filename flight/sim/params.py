"""The PX4 parameters the built-in vehicle serves over the MAVLink parameter protocol and honours
in its model. Defaults are PX4's stock SITL values (the ones read back in the recordings'
``summary.json``); INT32 parameters travel byte-wise in PARAM_VALUE's float field, as PX4 sends
them (MAVSDK decodes them that way for a PX4 autopilot).
"""
from __future__ import annotations

import math
import struct

from pymavlink.dialects.v20 import common as mavlink

FLOAT = mavlink.MAV_PARAM_TYPE_REAL32
INT = mavlink.MAV_PARAM_TYPE_INT32

#: name -> (default, type). The model reads every one of these but EKF2_RNG_CTRL and the two that
#: say which vehicle this is (SYS_AUTOSTART, SIH_VEHICLE_TYPE: a flat-ground simulator like PX4 SIH,
#: see flight.identity).
DEFAULTS: dict[str, tuple[float, int]] = {
    "NAV_ACC_RAD": (2.0, FLOAT),        # default waypoint acceptance radius (item param2 wins if > 0)
    "NAV_MC_ALT_RAD": (0.8, FLOAT),     # vertical acceptance radius (multicopter)
    "MPC_XY_CRUISE": (5.0, FLOAT),      # mission cruise speed unless DO_CHANGE_SPEED
    "MPC_XY_VEL_MAX": (12.0, FLOAT),
    "MPC_ACC_HOR": (3.0, FLOAT),
    "MPC_JERK_AUTO": (4.0, FLOAT),
    "MPC_XY_TRAJ_P": (0.5, FLOAT),      # share of MPC_ACC_HOR used to size the corner speed
    "MPC_XY_ERR_MAX": (2.0, FLOAT),     # trajectory slows when the vehicle lags this much
    "MPC_YAW_MODE": (0, INT),
    "MPC_YAWRAUTO_MAX": (45.0, FLOAT),
    "MPC_TKO_SPEED": (1.5, FLOAT),
    "MPC_TKO_RAMP_T": (3.0, FLOAT),
    "MPC_SPOOLUP_TIME": (1.0, FLOAT),
    "MPC_LAND_SPEED": (0.7, FLOAT),
    "MPC_LAND_ALT1": (10.0, FLOAT),
    "MPC_LAND_ALT2": (5.0, FLOAT),
    "MPC_Z_V_AUTO_UP": (3.0, FLOAT),
    "MPC_Z_V_AUTO_DN": (1.5, FLOAT),
    "MPC_Z_VEL_MAX_DN": (1.5, FLOAT),
    "MPC_ACC_UP_MAX": (4.0, FLOAT),
    "MPC_ACC_DOWN_MAX": (3.0, FLOAT),
    "MPC_XY_P": (0.95, FLOAT),
    "MPC_XY_VEL_P_ACC": (1.8, FLOAT),
    "EKF2_RNG_CTRL": (1, INT),          # served for the client's profile; the model has no estimator
    "MPC_Z_P": (1.0, FLOAT),
    "MPC_Z_VEL_P_ACC": (4.0, FLOAT),
    "MPC_XY_VEL_I_ACC": (0.4, FLOAT),
    "MPC_XY_VEL_D_ACC": (0.2, FLOAT),
    "MPC_Z_VEL_I_ACC": (2.0, FLOAT),
    "MIS_TAKEOFF_ALT": (2.5, FLOAT),
    "MIS_YAW_ERR": (12.0, FLOAT),
    "RTL_RETURN_ALT": (30.0, FLOAT),
    "COM_DISARM_LAND": (2.0, FLOAT),
    "COM_DISARM_PRFLT": (10.0, FLOAT),
    "LNDMC_TRIG_TIME": (1.0, FLOAT),
    "NAV_DLL_ACT": (0, INT),
    "COM_RCL_EXCEPT": (7, INT),
    "SDLOG_MODE": (0, INT),
    "SYS_AUTOSTART": (10040, INT),      # PX4's SIH quadrotor X airframe, the one this vehicle imitates
    "SIH_VEHICLE_TYPE": (0, INT),       # SIH's group (0: multicopter); with SYS_AUTOSTART it says "PX4 SIH"
    "MAV_SYS_ID": (1, INT),
}


class ParamStore:
    """Named PX4 parameters with their MAVLink types; ``index`` order is stable."""

    def __init__(self, overrides: dict[str, float] | None = None):
        self._values = {k: float(v) for k, (v, _) in DEFAULTS.items()}
        self._types = {k: t for k, (_, t) in DEFAULTS.items()}
        self.names = list(DEFAULTS)
        for k, v in (overrides or {}).items():
            self.set(k, v)

    def __getitem__(self, name: str) -> float:
        return self._values[name]

    def __contains__(self, name: str) -> bool:
        return name in self._values

    def get(self, name: str, default: float | None = None) -> float | None:
        return self._values.get(name, default)

    def type_of(self, name: str) -> int:
        return self._types[name]

    def set(self, name: str, value: float) -> float:
        """Set a known parameter (KeyError for an unknown name, ValueError for a non-finite value)."""
        if name not in self._values:
            raise KeyError(name)
        v = float(value)
        if not math.isfinite(v):
            raise ValueError(f"{name}: value must be finite")
        if self._types[name] == INT:
            v = float(int(round(v)))
        self._values[name] = v
        return v

    def encode(self, name: str) -> float:
        """The float PARAM_VALUE carries: the value for REAL32, the int's bytes for INT32."""
        v = self._values[name]
        if self._types[name] == INT:
            return float(struct.unpack("<f", struct.pack("<i", int(v)))[0])
        return v

    def decode(self, name: str, raw: float, param_type: int) -> float:  # noqa: ARG002 (encode's twin)
        """Value of a PARAM_SET (byte-wise ints as PX4 expects; a plain float also accepted)."""
        if param_type in (INT, mavlink.MAV_PARAM_TYPE_UINT32, mavlink.MAV_PARAM_TYPE_INT16,
                          mavlink.MAV_PARAM_TYPE_UINT16, mavlink.MAV_PARAM_TYPE_INT8, mavlink.MAV_PARAM_TYPE_UINT8):
            return float(struct.unpack("<i", struct.pack("<f", raw))[0])
        return float(raw)

    def as_dict(self) -> dict[str, float]:
        return dict(self._values)
