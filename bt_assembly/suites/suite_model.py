"""What a validated suite is: its scenarios, their conditions, seeds and expectations, and its
controllers (read from YAML by :mod:`bt_assembly.suites.suite`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

from bt_assembly.argtypes import SEED_MAX
from bt_assembly.config import did_you_mean
from bt_assembly.errors import ConfigError
from bt_assembly.sim.scenario import Scenario, default_scenario
from bt_assembly.suites.controllers import ControllerSpec

HELDOUT_SHIFT = 10**6
"""The default held-out seeds of ``adapt``: the tuning seeds plus this."""


@dataclass(frozen=True)
class Seeds:
    """``base + i`` for episode ``i`` (``explicit`` is None), or an explicit list."""

    base: int = 0
    explicit: tuple[int, ...] | None = None

    def first(self, n: int) -> list[int]:
        """The seeds of the first ``n`` episodes; more than an explicit list holds is a
        :class:`ConfigError`."""
        if self.explicit is not None:
            if n > len(self.explicit):
                raise ConfigError(f"{n} episodes need {n} seeds; the list holds "
                                  f"{len(self.explicit)}", field="seeds")
            return list(self.explicit[:n])
        return [self.base + i for i in range(n)]

    def shifted(self, offset: int) -> Seeds:
        """Every seed plus ``offset`` (``--seed-offset``: the same rows on fresh seeds); a
        seed that would leave ``[0, 2**63 - 1]`` is a :class:`ConfigError`."""
        for s in (self.base,) if self.explicit is None else self.explicit:
            if not 0 <= s + offset <= SEED_MAX:
                raise ConfigError(f"seed {s} + {offset} is outside [0, {SEED_MAX}]",
                                  field="--seed-offset")
        if self.explicit is None:
            return Seeds(base=self.base + offset)
        return Seeds(explicit=tuple(s + offset for s in self.explicit))

    def as_json(self) -> Any:
        """The seeds as a suite file writes them: the explicit list, or ``{"base": N}``."""
        return list(self.explicit) if self.explicit is not None else {"base": self.base}


@dataclass(frozen=True)
class SuiteScenario:
    """One named scenario of a suite: conditions (validated scenario fields), episode counts,
    seeds and expectations per controller (validated
    :data:`~bt_assembly.suites.suite.EXPECT_PARAMS` dicts)."""

    name: str
    description: str
    conditions: dict[str, Any]
    episodes: int
    episodes_ci: int
    seeds: Seeds
    expect: dict[str, dict[str, Any]]
    suite_name: str = ""
    file: str = ""
    line: int | None = None
    tuning_seeds: Seeds | None = None
    heldout_seeds: Seeds | None = None

    def adapt_seeds(self, tuning: int, heldout: int) -> tuple[list[int], list[int]]:
        """The first ``tuning`` tuning seeds (default: the scenario's seeds) and the first
        ``heldout`` held-out seeds (default: the tuning seeds + 10**6) of ``bt-assembly
        adapt``; a seed in both is a :class:`ConfigError`."""
        tun = (self.tuning_seeds or self.seeds).first(tuning)
        held_from = self.heldout_seeds or (self.tuning_seeds or self.seeds).shifted(HELDOUT_SHIFT)
        held = held_from.first(heldout)
        both = sorted(set(tun) & set(held))
        if both:
            raise ConfigError(f"held-out seed {both[0]} is also a tuning seed (of "
                              f"{tuning} tuning and {heldout} held-out seeds)",
                              file=self.file, line=self.line,
                              field=f"scenarios.{self.name}.heldout_seeds")
        return tun, held

    def scenario(self) -> Scenario:
        """The scenario (defaults = the paper's conditions) with this scenario's conditions."""
        sc = default_scenario().with_overrides({**self.conditions, "name": self.name},
                                               where=f"{self.file}: {self.name}")
        return Scenario(sc.values, f"{self.file}#{self.name}")

    def seed_list(self, n: int | None = None) -> list[int]:
        """The seeds of ``n`` episodes (default: the scenario's ``episodes``)."""
        return self.seeds.first(self.episodes if n is None else n)

    def conditions_json(self) -> dict[str, Any]:
        """The conditions for JSON: a range as ``[lo, hi]``, a fixed value as the number."""
        out: dict[str, Any] = {}
        for k, v in self.conditions.items():
            if isinstance(v, tuple):
                out[k] = v[0] if v[0] == v[1] else list(v)
            else:
                out[k] = v
        return out


@dataclass(frozen=True)
class Suite:
    """A suite: its file, tree and gains, the controllers it runs and its scenarios."""

    name: str
    file: str
    description: str
    tree: str
    gains: str
    controllers: tuple[ControllerSpec, ...]
    scenarios: tuple[SuiteScenario, ...] = field(default_factory=tuple)

    def names(self) -> list[str]:
        """The scenario names, in file order."""
        return [s.name for s in self.scenarios]

    def get(self, name: str) -> SuiteScenario:
        """The scenario ``name``; an unknown name is a :class:`ConfigError` with a did-you-mean."""
        for s in self.scenarios:
            if s.name == name:
                return s
        raise ConfigError(f"no scenario {name!r} in suite {self.name!r}"
                          f"{did_you_mean(name, self.names())}", file=self.file)

    def with_seed_offset(self, offset: int) -> Suite:
        """This suite with every scenario's seeds shifted by ``offset`` (:meth:`Seeds.shifted`):
        the same conditions on seeds no expectation was set from."""
        if not offset:
            return self
        return replace(self, scenarios=tuple(replace(s, seeds=s.seeds.shifted(offset))
                                             for s in self.scenarios))

    def select(self, names: Sequence[str] | None) -> list[SuiteScenario]:
        """The named scenarios in the order given (all, in file order, when None/empty)."""
        if not names:
            return list(self.scenarios)
        return [self.get(n) for n in names]


def seeds_text(seeds: Sequence[int]) -> str:
    """``100-139`` for a consecutive run, else the seeds joined by commas."""
    s = list(seeds)
    if not s:
        return "-"
    if len(s) > 2 and s == list(range(s[0], s[0] + len(s))):
        return f"{s[0]}-{s[-1]}"
    return ", ".join(str(x) for x in s)
