"""Vehicle signals built as the formula reads them, from the trajectory columns.

A `SignalTable` maps each signal name to its (width, K, N+1) array like the dict of
`signals.trajectory_signals`, but builds a signal only when it is first read, and gives a
vector signal's components (``components``: the columns themselves, (K, N+1) views) to
a reader that takes it component by component (a box distance, a band of rotor speeds),
so such a signal is never stacked into a copy. ``prefix(n)`` gives the first n samples
of every signal as lazily: a derived signal (speed, course) read only there is computed
only there.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping

import numpy as np

from stlmission.compiler.semantics.signals import SignalRecipe, column_array, signal_recipe


class LazySignals(Mapping[str, np.ndarray]):
    """A signal table whose signals are built when read; see `SignalTable`."""

    def components(self, name: str) -> list[np.ndarray]:
        """The (K, n) components of signal ``name``, without stacking them."""
        raise NotImplementedError

    def prefix(self, samples: int) -> LazySignals:
        """The first ``samples`` samples of every signal (views, built when read)."""
        raise NotImplementedError


class SignalTable(LazySignals):
    """The vehicle signals ``names`` of trajectory ``columns`` (see
    `signals.trajectory_signals` for the arguments), each built on first read. Missing
    columns raise `signals.TrajectoryError` here, before anything is read. A value set
    by key (a frame's signal computed once per table) is kept as given."""

    def __init__(self, columns: Mapping[str, np.ndarray], names: Iterable[str],
                 rotor_count: int, force_coefficient: float | None, dimension: int = 3,
                 kind: str = "multirotor"):
        self._recipes: dict[str, SignalRecipe] = {
            name: signal_recipe(name, columns, rotor_count, force_coefficient, dimension,
                                kind)
            for name in sorted(names)}
        self._columns = {c: column_array(columns[c])
                         for recipe in self._recipes.values() for c in recipe.columns}
        self._built: dict[str, np.ndarray] = {}
        self._length = max((c.shape[1] for c in self._columns.values()), default=0)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.first_samples(name, self._length)

    def first_samples(self, name: str, samples: int) -> np.ndarray:
        """Signal ``name`` on its first ``samples`` samples, (width, K, samples): built on
        those alone unless a longer build is already there."""
        value = self._built.get(name)
        if value is None or value.shape[2] < min(samples, self._length):
            recipe = self._recipes[name]  # KeyError for a signal the table does not hold
            value = recipe.build([self._columns[c][:, :samples] for c in recipe.columns])
            self._built[name] = value
        return value if value.shape[2] <= samples else value[:, :, :samples]

    def __setitem__(self, name: str, value: np.ndarray) -> None:
        self._built[name] = value

    def __contains__(self, name: object) -> bool:
        return name in self._built or name in self._recipes

    def __iter__(self) -> Iterator[str]:
        return iter(dict.fromkeys([*self._recipes, *self._built]))

    def __len__(self) -> int:
        return len(self._recipes.keys() | self._built.keys())

    def components(self, name: str, samples: int | None = None) -> list[np.ndarray]:
        samples = self._length if samples is None else samples
        recipe = self._recipes.get(name)
        if name in self._built or recipe is None or recipe.derive is not None:
            return list(self.first_samples(name, samples))
        return [self._columns[c][:, :samples] for c in recipe.columns]

    def prefix(self, samples: int) -> LazySignals:
        return SignalPrefix(self, samples)

    def shapes(self) -> set[tuple[int, int]]:
        """(K, N+1) of every column read and every signal set, without building any."""
        return ({c.shape for c in self._columns.values()}
                | {v.shape[1:] for v in self._built.values()})


class SignalPrefix(LazySignals):
    """The first ``samples`` samples of a `SignalTable`'s signals (views)."""

    def __init__(self, table: SignalTable, samples: int):
        self._table = table
        self._samples = samples

    def __getitem__(self, name: str) -> np.ndarray:
        return self._table.first_samples(name, self._samples)

    def __contains__(self, name: object) -> bool:
        return name in self._table

    def __iter__(self) -> Iterator[str]:
        return iter(self._table)

    def __len__(self) -> int:
        return len(self._table)

    def components(self, name: str) -> list[np.ndarray]:
        return self._table.components(name, self._samples)

    def prefix(self, samples: int) -> LazySignals:
        return SignalPrefix(self._table, min(samples, self._samples))


def signal_shapes(signals: Mapping[str, np.ndarray]) -> set[tuple[int, int]]:
    """(K, N+1) of every signal (width, K, N+1), a lazy table's without building any."""
    if isinstance(signals, SignalTable):
        return signals.shapes()
    return {v.shape[1:] for v in signals.values()}


def signal_prefix(signals: Mapping[str, np.ndarray], samples: int) -> Mapping[str, np.ndarray]:
    """The first ``samples`` samples of every signal (views); a lazy table's as lazily."""
    if isinstance(signals, LazySignals):
        return signals.prefix(samples)
    return {name: v[:, :, :samples] for name, v in signals.items()}
