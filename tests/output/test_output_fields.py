"""The field-metadata convention (fesed.output.fields): every field a writer puts in a file is in the folder's
fields.json with SI units, read back from the files themselves (XDMF attributes, .vtu point and cell data).

The sheet-flow files (.csv, .npz, force networks) are checked on a coupled run in
tests/sheetflow_output/test_sheetflow_output_run.py.
"""
from __future__ import annotations

import re
from pathlib import Path

from mpi4py import MPI

import meshio
import numpy as np
import pytest

from fesed.output.fields import (FLUID_FIELDS, PARTICLE_FIELDS, PROFILE_FIELDS, TRANSPORT_FIELDS, describe,
                                 read_fields)
from fesed.output.vtk import ParticleSeries
from fesed.sheetflow.writers import PROFILE_CSV_COLUMNS, TRANSPORT_COLUMNS

#: the name suffix of each unit in a CSV column name (transport_csv's q_fluid_m2_s)
UNIT_SUFFIX = {"m^2/s": "_m2_s", "m/s": "_m_s", "s": "_s", "m": "_m"}


def test_a_field_without_units_is_refused_before_anything_is_written(tmp_path):
    with pytest.raises(KeyError, match="'mystery'.*fesed.output.fields"):
        describe(tmp_path, "a.npz", PROFILE_FIELDS, ["y", "mystery"])
    assert not (tmp_path / "fields.json").exists()
    describe(tmp_path, "a.npz", PROFILE_FIELDS, ["y"])
    describe(tmp_path, "b.csv", TRANSPORT_FIELDS, ["t_s"])
    y_info = {"units": "m", "description": PROFILE_FIELDS["y"].description}
    t_info = {"units": "s", "description": "time"}
    assert read_fields(tmp_path) == {"a.npz": {"y": y_info}, "b.csv": {"t_s": t_info}}


@pytest.mark.parametrize("columns", [TRANSPORT_COLUMNS, PROFILE_CSV_COLUMNS])
def test_every_dimensional_csv_column_names_its_unit(columns):
    table = TRANSPORT_FIELDS if columns is TRANSPORT_COLUMNS else PROFILE_FIELDS
    dimensional = [c for c in columns if table[c].units != "1"]
    assert len(dimensional) >= 4
    for c in dimensional:
        assert c.endswith(UNIT_SUFFIX[table[c].units]), c


def test_particle_snapshots_describe_every_point_field(tmp_path):
    n = 5
    rng = np.random.default_rng(1)
    series = ParticleSeries(tmp_path)
    forces = {k: rng.normal(size=(n, 3)) for k in ("drag", "lift", "pressure", "buoyancy", "added_mass")}
    forces["fluid_force"] = sum(forces.values())
    for t in (0.0, 0.1):
        series.write(t, rng.uniform(size=(n, 3)), radius=np.full(n, 1e-3), velocity=np.zeros((n, 3)),
                     omega=np.zeros((n, 3)), force=np.zeros((n, 3)), contacts=np.zeros(n, int),
                     ids=np.arange(n), frozen=np.zeros(n, bool), extra=forces)
    cat = read_fields(tmp_path)
    assert list(cat) == ["particles_*.vtu"]
    for path in sorted(tmp_path.glob("particles_*.vtu")):
        names = set(meshio.read(path).point_data)
        assert names == set(cat["particles_*.vtu"]) and len(names) == 13
        for name in names:
            assert cat["particles_*.vtu"][name]["units"] == PARTICLE_FIELDS[name].units
    vtu = cat["particles_*.vtu"]
    assert vtu["drag"]["units"] == "N" and vtu["omega"]["units"] == "rad/s"
    with pytest.raises(KeyError, match="'temperature'"):
        series.write(0.2, np.zeros((n, 3)), radius=np.ones(n), velocity=np.zeros((n, 3)),
                     omega=np.zeros((n, 3)), force=np.zeros((n, 3)), contacts=np.zeros(n, int),
                     ids=np.arange(n), frozen=np.zeros(n, bool), extra={"temperature": np.zeros(n)})
    assert len(list(tmp_path.glob("particles_*.vtu"))) == 2        # the refused snapshot wrote nothing


def test_fluid_xdmf_describes_every_attribute(tmp_path):
    from fesed.fluid import ChannelConfig, FluidConfig, OscillatoryForcing
    from fesed.fluid.channel import VANSChannel

    cfg = ChannelConfig(length=0.01, height=0.02, depth=None, nx=2, ny=4, grading=2.0, cell="quadrilateral",
                        forcing=OscillatoryForcing(0.1, 0.02, 5.0), fluid=FluidConfig(dt=0.05))
    out = Path(MPI.COMM_WORLD.bcast(str(tmp_path), root=0))
    ch = VANSChannel(cfg, eps_f=True, output_dir=str(out))
    ch.advance(0.1, sample_every=0.05)
    ch.close()
    names = set(re.findall(r'<Attribute Name="([^"]+)"', (out / "fluid.xdmf").read_text()))
    cat = read_fields(out)
    assert names >= {"u", "p", "eps_f"} and names == set(cat["fluid.xdmf"])
    assert {n: cat["fluid.xdmf"][n]["units"] for n in names} == {n: FLUID_FIELDS[n].units for n in names}
    assert cat["fluid.xdmf"]["p"]["units"] == "Pa" and cat["fluid.xdmf"]["u"]["units"] == "m/s"
