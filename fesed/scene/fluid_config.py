"""The solver configuration of a scene's ``[fluid]`` table: ``fesed.fluid.ChannelConfig`` (with its
``FluidConfig``, ``SchemeConfig``, ``SGSConfig`` and forcing) or ``fesed.column.ColumnConfig``, built from
the mirrored tables (:mod:`fesed.scene.fluid_tables`); the solvers' own ValueErrors come back as
:class:`SceneError` messages with the scene's dotted keys."""

from __future__ import annotations

import re
from typing import Any

from fesed.column.config import ColumnConfig
from fesed.fluid.config import (ChannelConfig, FluidConfig, OscillatoryForcing, SchemeConfig, SGSConfig,
                                SteadyForcing)
from fesed.scene.fluid_tables import Fluid
from fesed.scene.schema import SceneError


_FORCING_KEYS = ("u1", "u2", "period", "dpdx")


def _config_path(cls: str, name: str) -> str:
    """Dotted scene key of the solver field ``cls.name`` (as named in the solvers' ValueErrors)."""
    if cls == "ColumnConfig":
        return f"fluid.forcing.{name}" if name in _FORCING_KEYS else f"fluid.column.{name}"
    table = {
        "ChannelConfig": "fluid.channel",
        "FluidConfig": "fluid.channel",
        "SchemeConfig": "fluid.channel.scheme",
        "SGSConfig": "fluid.channel.sgs",
        "OscillatoryForcing": "fluid.forcing",
    }.get(cls)
    if cls == "SteadyForcing":
        return "fluid.forcing.dpdx"
    return f"{table}.{name}" if table else f"{cls}.{name}"


def _reword(message: str, where: str) -> str:
    """A solver's ValueError "ChannelConfig.cell = 'x' ..." with the scene's key: "fluid.channel.cell = ..."."""
    m = re.match(r"([A-Z]\w*)\.(\w+)(.*)", message, re.DOTALL)
    if m:
        return _config_path(m.group(1), m.group(2)) + m.group(3)
    return f"{where}: {message}"


def _build(cls: type, kwargs: dict, where: str, errs: list[str]) -> Any:
    try:
        return cls(**kwargs)
    except (ValueError, TypeError) as e:
        errs.append(_reword(str(e), where))
        return None


def _mirrored(table: Any, cls: type) -> dict:
    """The fields of scene table ``table`` that mirror dataclass ``cls``, by their names there."""
    return {src: getattr(table, name) for name, (c, src) in type(table).__mirror__.items() if c is cls}


def fluid_config(fluid: Fluid) -> ChannelConfig | ColumnConfig:
    """The solver configuration of a resolved ``[fluid]`` table; raises SceneError with the scene's keys."""
    errs: list[str] = []
    f = fluid.forcing
    if fluid.mode == "column":
        kw = _mirrored(fluid.column, ColumnConfig)
        if f.kind == "wave":
            kw.update(u1=f.u1, u2=f.u2, period=f.period, dpdx=None)
        else:
            kw.update(period=None, dpdx=f.dpdx)
        cfg = _build(ColumnConfig, kw, "fluid.column", errs)
    else:
        ch = fluid.channel
        scheme = _build(SchemeConfig, _mirrored(ch.scheme, SchemeConfig), "fluid.channel.scheme", errs)
        sgs = _build(SGSConfig, _mirrored(ch.sgs, SGSConfig), "fluid.channel.sgs", errs)
        if f.kind == "wave":
            forcing = _build(
                OscillatoryForcing, {"u1": f.u1, "u2": f.u2, "period": f.period}, "fluid.forcing", errs
            )
        else:
            forcing = _build(SteadyForcing, {"f_x_value": -f.dpdx / ch.rho}, "fluid.forcing", errs)
        cfg = None
        if not errs:
            props = _build(
                FluidConfig,
                {**_mirrored(ch, FluidConfig), "scheme": scheme, "sgs": sgs},
                "fluid.channel",
                errs,
            )
            kw = _mirrored(ch, ChannelConfig)
            kw["depth"] = None if kw["depth"] == 0 else kw["depth"]
            if props is not None:
                cfg = _build(ChannelConfig, {**kw, "fluid": props, "forcing": forcing}, "fluid.channel", errs)
    if errs:
        raise SceneError(errs)
    return cfg



def fluid_dt(cfg: ChannelConfig | ColumnConfig) -> float:
    """The fluid time step (s) of a solver configuration."""
    return cfg.fluid.dt if isinstance(cfg, ChannelConfig) else cfg.time_step

