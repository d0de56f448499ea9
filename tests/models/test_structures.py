import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from evoctl.errors import ConfigError
from evoctl.models import (
    STRUCTURES,
    LinearModel,
    Structure,
    discretize_batch,
    from_params,
    genes_from_model,
    get_structure,
    models_from_genes,
)
from evoctl.plants.heli2dof import HeliParams

NOMINAL = from_params(HeliParams())


def test_known_structures():
    assert set(STRUCTURES) == {"paper", "extended"}
    assert STRUCTURES["paper"].genes == ("k11", "k12", "k21", "k22")
    assert STRUCTURES["paper"].columns == (0, 1, 2, 3)
    assert STRUCTURES["extended"].genes == LinearModel._fields
    assert STRUCTURES["extended"].n_genes == 6
    with pytest.raises(TypeError):
        STRUCTURES["mine"] = STRUCTURES["paper"]  # type: ignore[index]


def test_paper_structure_keeps_the_fixed_damping_rates(rng):
    genes = rng.normal(size=(7, 4))
    models = models_from_genes(genes, "paper", NOMINAL)
    assert models.shape == (7, 6) and models.dtype == np.float64
    assert models.flags.c_contiguous
    np.testing.assert_array_equal(models[:, :4], genes)
    np.testing.assert_array_equal(models[:, 4], NOMINAL.a_p)
    np.testing.assert_array_equal(models[:, 5], NOMINAL.a_y)
    # the batch goes straight into the kernels
    ad, _ = discretize_batch(models, 0.01)
    assert ad.shape == (7, 4, 4)


def test_extended_structure_needs_no_fixed_model(rng):
    genes = rng.normal(size=(3, 6))
    np.testing.assert_array_equal(models_from_genes(genes, "extended"), genes)
    np.testing.assert_array_equal(models_from_genes(genes, STRUCTURES["extended"], NOMINAL), genes)


def test_a_structure_of_ones_own():
    yaw_only = Structure("yaw", ("a_y", "k22"))
    models = models_from_genes([[1.0, 2.0]], yaw_only, NOMINAL)
    assert LinearModel(*models[0]) == NOMINAL._replace(a_y=1.0, k22=2.0)
    np.testing.assert_array_equal(genes_from_model(NOMINAL, yaw_only), [NOMINAL.a_y, NOMINAL.k22])


@given(
    genes=arrays(
        np.float64, st.tuples(st.integers(0, 5), st.just(4)), elements=st.floats(-1e6, 1e6)
    )
)
def test_genes_round_trip_through_models(genes):
    models = models_from_genes(genes, "paper", NOMINAL)
    for row, g in zip(models, genes, strict=True):
        np.testing.assert_array_equal(genes_from_model(LinearModel(*row), "paper"), g)


@pytest.mark.parametrize(
    ("args", "match"),
    [
        ((np.zeros((2, 6)), "paper", NOMINAL), r"shape \(P, 4\)"),
        ((np.zeros(4), "paper", NOMINAL), "shape"),
        ((np.zeros((2, 4)), "paper", None), "fixed"),
        ((np.zeros((2, 4)), "nope", NOMINAL), "allowed"),
        ((np.full((1, 4), np.nan), "paper", NOMINAL), "finite"),
        ((np.zeros((1, 1)), Structure("x", ("k11", "k11")), NOMINAL), "distinct"),
        ((np.zeros((1, 1)), Structure("x", ("b",)), NOMINAL), "distinct"),
        ((np.zeros((1, 4)), "paper", (1.0, 2.0)), "linear model"),
    ],
)
def test_bad_arguments_are_rejected(args, match):
    with pytest.raises(ConfigError, match=match):
        models_from_genes(*args)


def test_get_structure_names_the_allowed_values():
    assert get_structure("paper") is STRUCTURES["paper"]
    with pytest.raises(ConfigError, match=r"\['extended', 'paper'\]"):
        get_structure("Paper")
