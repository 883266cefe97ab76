"""Write ``docs/architecture.md``: the layers, what each may import, and the path of one setpoint.

``python -m tools.architecture [--output docs/architecture.md]``. Everything in the page is
taken from the code or checked against it when the page is written: the modules of each layer
and their first docstring lines from the tree, the import rules from :data:`LAYERS` (which
``tests/test_architecture.py`` holds every import in the tree to, function-level ones too), and
every hop of the setpoint's path from :data:`SETPOINT_PATH`, each of which must name an object
that exists. The test also fails when the page on disk is not what this module writes.
"""
from __future__ import annotations

import argparse
import ast
import importlib
import re
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_OUTPUT = ROOT / "docs" / "architecture.md"
PACKAGES = ("protocol", "sitl_sim", "gcs")


@dataclass(frozen=True, kw_only=True)
class Layer:
    """A package of the tree and the packages its modules may import (besides itself and third parties).

    ``exceptions`` maps one module to the further layers it alone may import, with the reason.
    """

    package: str
    may_import: tuple[str, ...]
    exceptions: dict[str, tuple[tuple[str, ...], str]] = field(default_factory=dict)


_GCS_BASE = ("gcs.defaults", "gcs.formation", "gcs.scenarios", "gcs.record")
LAYERS: tuple[Layer, ...] = (
    Layer(package="protocol", may_import=()),
    Layer(package="sitl_sim", may_import=("protocol",),
          exceptions={"sitl_sim.cli": (("gcs.scenarios",),
                                       "`sitl-fleet --scenario` reads the fleet's homes from the GCS's scenario "
                                       "files, imported only when the option is given"),
                      "sitl_sim.live_target": (("gcs.scenarios",),
                                               "the live-target process plays a scenario's [target] script, read "
                                               "from the GCS's scenario files")}),
    Layer(package="gcs.defaults", may_import=()),
    Layer(package="gcs.formation", may_import=("gcs.defaults",)),
    Layer(package="gcs.scenarios", may_import=("gcs.defaults", "gcs.formation"),
          exceptions={"gcs.scenarios.live": (("protocol",),
                                             "a live target or traffic names the MAVLink message it reports "
                                             "in by protocol.track_report's source names"),
                      "gcs.scenarios.mission_file": (("protocol",),
                                                     "a mission file's waypoints are MAVLink mission items, moved "
                                                     "to the fleet frame by protocol.frames")}),
    Layer(package="gcs.record", may_import=("gcs.defaults", "gcs.formation", "gcs.scenarios")),
    Layer(package="gcs.offline", may_import=(*_GCS_BASE, "sitl_sim")),
    Layer(package="gcs.study", may_import=(*_GCS_BASE, "gcs.offline")),
    Layer(package="gcs.flight", may_import=("protocol", *_GCS_BASE)),
    Layer(package="gcs.display", may_import=("protocol", *_GCS_BASE, "gcs.flight")),
    Layer(package="gcs.paper", may_import=(*_GCS_BASE, "gcs.offline", "gcs.study", "gcs.flight")),
    Layer(package="gcs.cli", may_import=("protocol", "sitl_sim", *_GCS_BASE, "gcs.offline", "gcs.study", "gcs.flight",
                                         "gcs.display", "gcs.paper")),
)


@dataclass(frozen=True)
class Hop:
    """One step of a setpoint's path: the object that takes it (``module:qualified.name``) and what it does."""

    target: str
    does: str


SETPOINT_PATH: tuple[Hop, ...] = (
    Hop("gcs.flight.run:FormationFlight._formation",
        "at each tick due in vehicle time, samples the fleet (every vehicle's latest state in the fleet frame, "
        "ENU, m) and asks the controller for setpoints."),
    Hop("gcs.formation.controller:FormationController.tick",
        "evaluates the law on the measured state at formation time t, with the scenario's target and obstacles."),
    Hop("gcs.formation.law:formation_forces",
        "the total force on each vehicle: the leader's eq. (13), the members' eq. (24), from the forces of "
        "`gcs.formation.potential` (eq. 6-23, as the errata reads them)."),
    Hop("gcs.formation.reference:ReferenceIntegrator.step",
        "steps each vehicle's reference point mass, model (1) with a_ref = u/m, exactly over one period (with its "
        "leash): the setpoint (p_ref, v_ref, a_ref) in the fleet frame."),
    Hop("gcs.flight.fleet:Fleet.send_setpoints", "hands every active vehicle its row."),
    Hop("gcs.flight.setpoints:setpoint_local_ned",
        "moves each row from the fleet frame into the vehicle's own local NED frame (its EKF origin), with "
        "`protocol.frames.enu_to_ned`."),
    Hop("gcs.flight.setpoints:SetpointStream.send_local_ned",
        "packs SET_POSITION_TARGET_LOCAL_NED (MAV_FRAME_LOCAL_NED, the type_mask of the setpoints' form, "
        "`SETPOINT_TYPE_MASKS`, built from named ignore bits: position, velocity and acceleration, or with "
        "`--setpoints position` position only) and sends it; notes the gap since the last one."),
    Hop("protocol.link:Link.send",
        "packs it as MAVLink 2 with pymavlink (the link's ids and sequence; signed when the link signs) and writes "
        "the datagram."),
    Hop("protocol.link:UdpLink.datagram_received",
        "on the vehicle's port in `sitl-fleet`: parses it with pymavlink and hands it to the vehicle."),
    Hop("sitl_sim.endpoint:VehicleEndpoint.on_message", "dispatches it by message id."),
    Hop("sitl_sim.endpoint:VehicleEndpoint._on_local_target", "checks the frame the family accepts."),
    Hop("sitl_sim.setpoints:local_target",
        "decodes the fields the type_mask uses back into the fleet's ENU frame (`protocol.frames`), as a "
        "`Target`."),
    Hop("sitl_sim.autopilot:Autopilot.offer_target",
        "the personality takes it only in OFFBOARD / GUIDED and within its fence, or refuses it."),
    Hop("sitl_sim.autopilot:Autopilot.update",
        "each autopilot tick (40 Hz) turns the mode and the target into the reference the controller tracks "
        "(`ReferenceRow`)."),
    Hop("sitl_sim.fleet:SitlFleet.tick", "writes every changed row into the fleet's reference arrays and steps the physics."),
    Hop("sitl_sim.sim:QuadrotorFleet.advance", "runs the compiled loop over every vehicle at 400 Hz."),
    Hop("sitl_sim.control:control_one",
        "backstepping altitude, position and attitude loops, eq. (36)-(43): thrust and torques."),
    Hop("sitl_sim.model:rotor_speeds_one", "inverts the mixer, eq. (35): the four rotor speeds, within their limits."),
    Hop("sitl_sim.model:rk4_one", "integrates the nonlinear model, eq. (32)-(34), one RK4 step."),
)


def layer_of(module: str) -> str | None:
    """The layer (a :data:`LAYERS` package) a dotted module name belongs to; None outside them (``gcs.__main__``)."""
    best = None
    for layer in LAYERS:
        if module == layer.package or module.startswith(layer.package + "."):
            if best is None or len(layer.package) > len(best):
                best = layer.package
    return best


def modules() -> Iterator[tuple[str, Path]]:
    """Every module of the tree's packages: (dotted name, path)."""
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            parts = path.relative_to(ROOT).with_suffix("").parts
            yield ".".join(parts[:-1] if parts[-1] == "__init__" else parts), path


def imports_of(path: Path) -> Iterator[tuple[str, int]]:
    """The tree's modules that ``path`` imports anywhere in it (function-level too): (module, line)."""
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module + "." + alias.name for alias in node.names]  # `from gcs import x` imports gcs.x
        else:
            continue
        for name in names:
            if name.split(".")[0] in PACKAGES:
                yield name, node.lineno


def violations() -> list[str]:
    """Every import that breaks :data:`LAYERS`, one line each (``path:line: a imports b``)."""
    rules = {layer.package: layer for layer in LAYERS}
    found = []
    for module, path in modules():
        source = layer_of(module)
        if source is None:
            continue
        rule = rules[source]
        allowed = {source, *rule.may_import}
        for exception_module, (extra, _why) in rule.exceptions.items():
            if module == exception_module:
                allowed.update(extra)
        for imported, line in imports_of(path):
            target = layer_of(imported)
            if target is not None and target not in allowed:
                found.append(f"{path.relative_to(ROOT)}:{line}: {source} may not import {target} ({imported})")
    return found


def resolve(target: str) -> object:
    """The object a hop names (``module:qualified.name``); raises LookupError when it does not exist."""
    module_name, _, qualname = target.partition(":")
    try:
        obj: object = importlib.import_module(module_name)
    except ImportError as exc:
        raise LookupError(f"setpoint path: no module {module_name!r} ({exc})") from None
    for part in filter(None, qualname.split(".")):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            raise LookupError(f"setpoint path: {module_name} has no {qualname!r}") from None
    return obj


_SPHINX_ROLE = re.compile(r":(?:mod|func|class|meth|data|attr):`~?([^`]+)`")


def _summary(path: Path) -> str:
    """The first paragraph of a module's docstring, on one line, in Markdown."""
    doc = ast.get_docstring(ast.parse(path.read_text())) or ""
    text = " ".join(doc.split("\n\n")[0].split())
    return _SPHINX_ROLE.sub(r"`\1`", text).replace("``", "`")


def render() -> str:
    """The page, from the tree as it is now."""
    out = ["# Architecture", "",
           "This file is generated; do not edit it. It was written by `python -m tools.architecture` from the "
           "code: the layers and their modules from the tree, the import rules from `tools/architecture.py` "
           "(`tests/test_architecture.py` holds every import to them and fails when this page is stale).", "",
           "Two processes speak MAVLink 2 over UDP (or TCP): `sitl-fleet` simulates the vehicles, `gcs` flies "
           "them. Everything the ground station knows of a vehicle comes over MAVLink, so flying the "
           "simulated fleet and flying ArduPilot or PX4 is the same code path.", "",
           "## Layers", "",
           "From the bottom up. A layer imports only itself, the layers named beside it, and third-party "
           "packages.", ""]
    by_layer: dict[str, list[tuple[str, Path]]] = {layer.package: [] for layer in LAYERS}
    for module, path in modules():
        layer = layer_of(module)
        if layer is not None:
            by_layer[layer].append((module, path))
    for layer in LAYERS:
        members = by_layer[layer.package]
        package_doc = next(_summary(p) for m, p in members if m == layer.package)
        allowed = ", ".join(f"`{name}`" for name in layer.may_import) or "nothing of ours"
        out += [f"### `{layer.package}`", "", package_doc, "", f"May import: {allowed}.", ""]
        for module, (extra, why) in layer.exceptions.items():
            out += [f"Exception: `{module}` may also import {', '.join(f'`{e}`' for e in extra)}: {why}.", ""]
        out += [f"- `{module}`: {_summary(path)}" for module, path in members if module != layer.package]
        out.append("")
    if SETPOINT_PATH:
        out += ["## The path of one setpoint", "",
                "From the formation force on one vehicle to its rotor speeds, each hop named as in the code:", ""]
        for number, hop in enumerate(SETPOINT_PATH, 1):
            resolve(hop.target)
            out.append(f"{number}. `{hop.target}`: {hop.does}")
        out.append("")
    return "\n".join(out)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m tools.architecture``: write the page."""
    parser = argparse.ArgumentParser(prog="python -m tools.architecture", description=__doc__.split("\n\n")[0])
    parser.add_argument("--output", type=Path, default=DEFAULT_OUTPUT, help="where to write (default %(default)s)")
    args = parser.parse_args(argv)
    args.output.write_text(render())
    print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
