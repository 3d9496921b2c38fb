"""PETSc options reach each sub-solve's KSP through its prefix (fesed.fluid.linear.SUBSOLVE_PREFIXES).

An option set in PETSc's options database before a solver is built (what PETSC_OPTIONS, petsc4py.init or a
CLI pass-through do) wins over the defaults and the scene's options, and the database is left as it was.
"""
import pytest
from petsc4py import PETSc

from fesed.column import ColumnConfig, ColumnSolver
from fesed.fluid.channel import VANSChannel
from fesed.fluid.config import ChannelConfig, FluidConfig, SchemeConfig, SGSConfig, SteadyForcing
from fesed.fluid.linear import SUBSOLVE_PREFIXES, subsolve_prefixes


@pytest.fixture
def database():
    """PETSc's options database, with the keys a test set removed afterwards."""
    db = PETSc.Options()
    before = set(db.getAll())
    yield db
    for key in set(db.getAll()) - before:
        db.delValue(key)


def small_channel(**fluid):
    return ChannelConfig(length=1.0, height=1.0, depth=None, nx=2, ny=2, cell="quadrilateral", start="rest",
                         forcing=SteadyForcing(1.0), fluid=FluidConfig(nu=1.0, dt=0.1, **fluid))


def test_database_option_changes_the_pressure_ksp(database):
    default = VANSChannel(small_channel()).solver.scheme.pressure.ksp.getType()
    database["fesed_pressure_ksp_type"] = "bcgs"
    database["fesed_momentum_ksp_rtol"] = 1e-5
    # the scene asks for gmres: the database (the command line) wins
    solver = VANSChannel(small_channel(scheme=SchemeConfig(petsc_options={"pressure": {"ksp_type": "gmres"}}))
                         ).solver
    assert default == "cg"
    assert solver.scheme.pressure.ksp.getType() == "bcgs"
    assert solver.scheme.momentum.ksp.getTolerances()[0] == pytest.approx(1e-5)
    assert solver.scheme.correction.ksp.getType() == "cg"        # another prefix: untouched
    solver.step()                                                 # the options hold for the solves too
    assert solver.scheme.pressure.ksp.getType() == "bcgs"
    # the database holds the user's options only, not the solver's defaults
    assert set(database.getAll()) >= {"fesed_pressure_ksp_type", "fesed_momentum_ksp_rtol"}
    assert not database.hasName("fesed_pressure_pc_type")


def test_every_sub_solve_prefix_is_listed():
    ipcs = VANSChannel(small_channel(sgs=SGSConfig(model="keqn"))).solver
    coupled = VANSChannel(small_channel(scheme=SchemeConfig(scheme="coupled"))).solver
    prefixes = {sub.prefix for sub in ipcs._subsolves() + coupled._subsolves()}
    assert prefixes == {"fesed_momentum_", "fesed_pressure_", "fesed_correction_", "fesed_pressure_update_",
                        "fesed_sgs_", "fesed_coupled_"}
    assert prefixes <= set(subsolve_prefixes()) == set(SUBSOLVE_PREFIXES)


@pytest.mark.parametrize("closure, prefix", [("laminar", "fesed_column_momentum_"),
                                             ("k-omega", "fesed_column_komega_")])
def test_database_option_reaches_the_column(database, closure, prefix):
    assert prefix in SUBSOLVE_PREFIXES
    database[prefix + "ksp_type"] = "gmres"
    database[prefix + "pc_type"] = "jacobi"
    col = ColumnSolver(ColumnConfig(closure=closure, n_cells=8))
    ksp = col._sub.ksp if closure == "laminar" else col._sub.snes.getKSP()
    assert (ksp.getType(), ksp.getPC().getType()) == ("gmres", "jacobi")
