"""``crane-pin cranes`` and ``crane-pin urdf``: the shipped cranes and URDF generation."""

from __future__ import annotations

from pathlib import Path

import typer

from crane_pin.cli.app import (
    PACKAGE_DIR_HELP,
    ROLE_HELP,
    app,
    echo,
    load_crane,
    parse_pairs,
    user_errors,
)
from crane_pin.description import CraneSpec, shipped_crane_names, shipped_spec, to_urdf
from crane_pin.exceptions import DescriptionError
from crane_pin.io import write_text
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
    spec: str = typer.Argument(..., help="Crane spec YAML file, a shipped crane name, or a "
                               "URDF file (checked and printed as it is)."),
    output: Path = typer.Option(None, "-o", "--output", help="URDF file to write (default: "
                                "print to stdout)."),
    role: list[str] = typer.Option(None, "--role", help=ROLE_HELP),
    package_dir: list[Path] = typer.Option(None, "--package-dir", help=PACKAGE_DIR_HELP),
) -> None:
    """Generate the URDF of a crane spec (YAML), checked by loading it into Pinocchio with its
    roles and meshes; a URDF file is checked the same way."""
    if spec in shipped_crane_names():
        text = to_urdf(shipped_spec(spec))
    elif Path(spec).suffix.lower() == ".urdf":
        try:
            text = Path(spec).read_text()
        except (OSError, UnicodeDecodeError) as exc:
            raise DescriptionError(f"{spec}: cannot read URDF ({exc})") from exc
    elif not Path(spec).exists():
        raise DescriptionError(f"{spec}: not a shipped crane ({', '.join(shipped_crane_names())})"
                               " nor a spec or URDF file")
    else:
        text = to_urdf(CraneSpec.from_yaml(spec))
    check_with_yourdfpy(text, spec)
    # the URDF must load, with all its roles and meshes
    if Path(spec).suffix.lower() == ".urdf":
        load_crane(spec, role, package_dir)
    else:
        load_urdf_string(text, source=spec, roles=parse_pairs(role, "--role") or None,
                         package_dirs=list(package_dir or ()))
    if output is None:
        typer.echo(text, nl=False)
    else:
        write_text(output, text)
        echo(f"wrote {output}")
