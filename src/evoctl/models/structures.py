"""Model structures: which parameters of the linear model the identification loop evolves.

A genome is a row of a population array (P, G); :func:`models_from_genes` turns the population into
the batch of models (P, 6) ``[k11, k12, k21, k22, a_p, a_y]`` that the numba kernels take, with
the parameters that the structure does not evolve taken from a fixed model.

References
----------
Tan, Cheong, Peng, 3.2: "k11, k12, k21, k22 are the unknown parameters to be evolved by the genetic
identification loop" (structure ``paper``); ``extended`` also evolves the damping rates.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from evoctl.errors import ConfigError
from evoctl.models.linear import FloatArray, LinearModel, check_model


class Structure(NamedTuple):
    """Which fields of :class:`LinearModel` are genes, in gene order."""

    name: str
    """Name used in files and on the command line."""
    genes: tuple[str, ...]
    """Evolved fields of :class:`LinearModel`, in the order of the genome's columns."""

    @property
    def n_genes(self) -> int:
        """Number of genes G."""
        return len(self.genes)

    @property
    def columns(self) -> tuple[int, ...]:
        """Column of each gene in the batch representation (P, 6)."""
        return tuple(LinearModel._fields.index(g) for g in self.genes)


STRUCTURES: Mapping[str, Structure] = MappingProxyType(
    {
        "paper": Structure("paper", ("k11", "k12", "k21", "k22")),
        "extended": Structure("extended", LinearModel._fields),
    }
)
"""The known structures by name: ``paper`` (a_p, a_y fixed) and ``extended`` (all six evolved)."""


def get_structure(structure: str | Structure) -> Structure:
    """Return the :class:`Structure` of that name, or check and return a given structure.

    Parameters
    ----------
    structure : str or Structure
        A name of :data:`STRUCTURES`, or a :class:`Structure` whose genes are distinct fields of
        :class:`LinearModel` (a structure of one's own is allowed).

    Returns
    -------
    Structure

    Raises
    ------
    ConfigError
        For an unknown name or a structure with unknown, repeated or no genes.
    """
    if isinstance(structure, Structure):
        genes = structure.genes
        if not genes or len(set(genes)) != len(genes) or not set(genes) <= set(LinearModel._fields):
            raise ConfigError(
                f"structure {structure.name!r} must evolve distinct fields of "
                f"{list(LinearModel._fields)}, got genes {list(genes)}"
            )
        return structure
    if structure not in STRUCTURES:
        raise ConfigError(f"unknown model structure {structure!r}; allowed: {sorted(STRUCTURES)}")
    return STRUCTURES[structure]


def models_from_genes(
    genes: npt.ArrayLike, structure: str | Structure, fixed: LinearModel | None = None
) -> FloatArray:
    """Batch of models (P, 6) from a population of genomes (P, G).

    Parameters
    ----------
    genes : array_like, shape (P, G)
        One genome per row, columns in the order of ``structure.genes``.
    structure : str or Structure
        A name of :data:`STRUCTURES` or one of its values.
    fixed : LinearModel or None, optional
        Values of the fields that the structure does not evolve (e.g. the nominal
        ``from_params(params)``); may be None only when the structure evolves all six.

    Returns
    -------
    ndarray, shape (P, 6), float64
        Rows ``[k11, k12, k21, k22, a_p, a_y]``, a new C-contiguous array.

    Raises
    ------
    ConfigError
        For an unknown structure, a shape that does not match, a value that is not finite, or a
        missing ``fixed`` model.
    """
    s = get_structure(structure)
    try:
        g = np.asarray(genes, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ConfigError(
            f"genes must be a numeric array of shape (P, {s.n_genes}): {exc}"
        ) from None
    if g.ndim != 2 or g.shape[1] != s.n_genes:
        raise ConfigError(
            f"genes of structure {s.name!r} must have shape (P, {s.n_genes}) with columns "
            f"{list(s.genes)}, got shape {g.shape}"
        )
    if not np.all(np.isfinite(g)):
        raise ConfigError("genes must hold finite numbers only")
    if fixed is None:
        if s.n_genes != len(LinearModel._fields):
            missing = [f for f in LinearModel._fields if f not in s.genes]
            raise ConfigError(
                f"structure {s.name!r} needs a fixed model for {missing}; got fixed=None"
            )
        base = np.zeros(len(LinearModel._fields))
    else:
        base = np.array(check_model(fixed), dtype=np.float64)
    out = np.tile(base, (g.shape[0], 1))
    out[:, list(s.columns)] = g
    return out


def genes_from_model(model: LinearModel, structure: str | Structure) -> FloatArray:
    """Return the genome (G,) of a model under a structure, e.g. to seed a population.

    Parameters
    ----------
    model : LinearModel
    structure : str or Structure

    Returns
    -------
    ndarray, shape (G,), float64
        The fields ``structure.genes`` of ``model``.
    """
    s = get_structure(structure)
    m = check_model(model)
    return np.array([m[c] for c in s.columns], dtype=np.float64)


__all__ = ["STRUCTURES", "Structure", "genes_from_model", "get_structure", "models_from_genes"]
