"""``/vehicles``: the vehicles this server may fly (configured, never a raw URL from a client)."""
from __future__ import annotations

from fastapi import APIRouter

from service.dependencies import JobsDep, SettingsDep
from service.problem_details import responses
from service.schemas import VehicleList, VehicleOut

router = APIRouter(prefix="/vehicles", tags=["vehicles"])


@router.get("", response_model=VehicleList, responses=responses(401), summary="configured vehicles")
def list_vehicles(settings: SettingsDep, jobs: JobsDep) -> VehicleList:
    return VehicleList(vehicles=[VehicleOut(name=v.name, kind=v.kind, url=v.url, description=v.description,
                                            busy=jobs.vehicle_busy(v.name)) for v in settings.vehicles])
