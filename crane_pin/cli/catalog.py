"""``crane-pin cranes`` and ``crane-pin urdf``: the shipped cranes and URDF generation."""

from __future__ import annotations

from pathlib import Path

import typer

from crane_pin.cli.app import app, echo, user_errors
from crane_pin.description import CraneSpec, shipped_crane_names, shipped_spec, to_urdf
from crane_pin.exceptions import DescriptionError
from crane_pin.model import load_urdf_string


@app.command("cranes")
@user_errors
def cranes() -> None:
    """List the shipped cranes with their main figures."""
    echo(f"{'name':<24}{'rope [m]':>9}{'links':>6}{'hook [t]':>9}{'CdA [m2]':>9}  hoist")
    for name in shipped_crane_names():
        spec = shipped_spec(name)
        echo(f"{name:<24}{spec.rope.length:>9.2f}{spec.rope.n_links:>6d}"
             f"{spec.hook.mass / 1000:>9.3f}{spec.hook.cda:>9.3f}  "
             f"{'yes' if spec.hoist else 'no'}")


def check_with_yourdfpy(urdf_text: str, source: str) -> None:
    """Parse and validate URDF text with yourdfpy, an independent parser (links, joints, limits)."""
    import io

    import yourdfpy

    try:
        robot = yourdfpy.URDF.load(io.StringIO(urdf_text), build_scene_graph=False,
                                   load_meshes=False)
        valid = robot.validate()
    except Exception as exc:  # yourdfpy raises assorted parser errors
        raise DescriptionError(f"{source}: yourdfpy cannot parse the generated URDF: {exc}") \
            from exc
    if not valid:
        raise DescriptionError(f"{source}: yourdfpy finds the generated URDF invalid")


@app.command("urdf")
@user_errors
def urdf(
    spec: str = typer.Argument(..., help="Crane spec YAML file, or a shipped crane name."),
    output: Path = typer.Option(None, "-o", "--output", help="URDF file to write (default: "
                                "print to stdout)."),
) -> None:
    """Generate the URDF of a crane spec (YAML), checked by loading it into Pinocchio."""
    crane_spec = (shipped_spec(spec) if spec in shipped_crane_names()
                  else CraneSpec.from_yaml(spec))
    text = to_urdf(crane_spec)
    check_with_yourdfpy(text, spec)
    load_urdf_string(text, source=spec)  # the URDF we write must load, with all its roles
    if output is None:
        typer.echo(text, nl=False)
    else:
        output.write_text(text)
        echo(f"wrote {output}")
