"""Drive a running gimbald with a Python client generated from api/openapi.json
(openapi-python-client), as a user of the generated client would.

Usage: generated_client.py BASE_URL CLIENT_DIR   (CLIENT_DIR on PYTHONPATH)

Checks that the union variants are real classes (PidController, SetpointReference, ...),
that a session built from them runs, and that the numbers agree with closed forms: with
constant torque u from rest, theta(t) = u t^2 / (2 a(phi)) and phi stays 0; the flat torus's
distance is sqrt(a dtheta^2 + jy dphi^2).
"""

import math
import os
import pathlib
import sys

base, client_dir = sys.argv[1], pathlib.Path(sys.argv[2])
from client import AuthenticatedClient  # noqa: E402
from client.api.geometry import distance  # noqa: E402
from client.api.sessions import create_session, delete_session, get_state, step_session  # noqa: E402
from client.models import (  # noqa: E402
    ConstantTorqueController,
    CreateSession,
    DistanceRequest,
    GeometryInertia,
    Angles,
    InertiaSpec,
    IntegratorSpec,
    MethodName,
    PidController,
    SetpointReference,
    StepDuration,
)

names = sorted(p.stem for p in (client_dir / "models").glob("*.py") if not p.stem.startswith("_"))
for wanted in ["pid_controller", "setpoint_reference", "sinusoid_reference", "direction_reference",
               "augmented_pd_controller", "geometric_pd_controller", "step_duration", "step_count"]:
    assert wanted in names, f"no model {wanted} in the generated client: {names}"

c = AuthenticatedClient(base_url=base, token=os.environ["GIMBALD_TOKEN"],
                        raise_on_unexpected_status=True)
a, u, t = 2.0 + 2.0, 0.1, 2.0  # a(0) = iz + jz cos^2 0 = 4
body = CreateSession(
    inertia=InertiaSpec(iz=2.0, jx=1.0, jy=4.0, jz=2.0),
    integrator=IntegratorSpec(method=MethodName.RK4, dt=0.001),
    controller=ConstantTorqueController.from_dict({"type": "constant_torque", "theta": u, "phi": 0.0}),
)
session = create_session.sync(client=c, body=body)
assert session is not None and hasattr(session, "id"), session
out = step_session.sync(str(session.id), client=c, body=StepDuration(duration=t))
state = get_state.sync(str(session.id), client=c)
expected = u * t * t / (2 * a)
assert abs(state.theta_unwrapped - expected) < 1e-12, (state.theta_unwrapped, expected)
assert state.phi_unwrapped == 0.0
delete_session.sync_detailed(str(session.id), client=c)

pid = create_session.sync(client=c, body=CreateSession(
    inertia=InertiaSpec(iz=2.0, jx=1.0, jy=4.0, jz=2.0),
    controller=PidController.from_dict({"type": "pid", "kp": [4.0, 4.0], "kd": [3.0, 3.0]}),
    reference=SetpointReference.from_dict({"type": "setpoint", "theta": 1.0, "phi": 0.5}),
))
assert type(pid.controller).__name__ == "PidController", type(pid.controller)
assert type(pid.reference).__name__ == "SetpointReference", type(pid.reference)

flat = GeometryInertia.from_dict({"iz": 1.5, "jx": 0.5, "jy": 3.0, "jz": 0.5})
d = distance.sync(client=c, body=DistanceRequest(
    inertia=flat,
    from_=Angles.from_dict({"theta": 0.0, "phi": 0.0}),
    to=Angles.from_dict({"theta": 1.0, "phi": 0.5}),
))
assert abs(d.distance - math.sqrt(2.0 * 1.0 + 3.0 * 0.25)) < 1e-12, d.distance
print(f"generated client: {len(names)} models, e.g. PidController, SetpointReference, "
      f"StepDuration; constant-torque and flat-distance closed forms hold")
