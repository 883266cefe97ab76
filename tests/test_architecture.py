"""The layers of docs/architecture.md hold in the code, and the page is what the code says now."""
from tools import architecture


def test_every_import_keeps_to_its_layer() -> None:
    assert architecture.violations() == []


def test_every_module_belongs_to_a_layer_and_every_layer_exists() -> None:
    names = [module for module, _path in architecture.modules()]
    outside = [m for m in names if architecture.layer_of(m) is None and not m.endswith("__main__") and m != "gcs"]
    assert outside == []
    assert {layer.package for layer in architecture.LAYERS} <= set(names)


def test_the_checker_sees_a_forbidden_import(tmp_path, monkeypatch) -> None:
    bad = tmp_path / "gcs" / "formation"
    bad.mkdir(parents=True)
    (bad / "__init__.py").write_text('"""law."""\n')
    (bad / "leak.py").write_text('"""leak."""\n\ndef f():\n    from gcs.flight.run import FormationFlight\n')
    monkeypatch.setattr(architecture, "ROOT", tmp_path)
    monkeypatch.setattr(architecture, "PACKAGES", ("gcs",))
    assert architecture.violations() == [
        "gcs/formation/leak.py:4: gcs.formation may not import gcs.flight (gcs.flight.run.FormationFlight)"]


def test_every_hop_of_the_setpoint_path_exists() -> None:
    for hop in architecture.SETPOINT_PATH:
        architecture.resolve(hop.target)


def test_the_page_is_current() -> None:
    assert architecture.DEFAULT_OUTPUT.read_text() == architecture.render(), \
        "docs/architecture.md is stale: run python -m tools.architecture"
