"""A user-style suite: a camera's 3×3 input matrix, fitted on one chart, checked on others.

The camera is colour-science's "Nikon 5100 (NPL)" sensitivities. The matrix (camera RGB →
XYZ, least squares) is fitted on the ColorChecker N Ohta under D65 and then checked, with the
plugin's ``check_transform(direction="camera->xyz")``, on another chart (BabelColor Average),
on saturated generated patches (``"narrowband"``) and under other lights (A, FL11), against
the spectral truth. Only the plugin's fixtures are used; run it with
``python -m pytest examples/test_camera_matrix.py -s`` to see the tables.
"""

from __future__ import annotations

import numpy as np
import pytest

CAMERA = "Nikon 5100 (NPL)"


@pytest.fixture(scope="module")
def nikon_matrix(chart_references):
    """camera RGB → XYZ, the 3×3 least-squares fit on the ColorChecker under D65."""
    train = chart_references("colorchecker", "D65")
    m, *_ = np.linalg.lstsq(train.sensor_rgb(CAMERA), train.xyz, rcond=None)

    def nikon_matrix(camera_rgb):
        return camera_rgb @ m

    return nikon_matrix


def test_fit_reproduces_its_training_chart(check_transform, nikon_matrix):
    """On the chart it was fitted on, under the fitting light: mean 0.99, max 2.78."""
    check_transform(nikon_matrix, direction="camera->xyz", sensor=CAMERA,
                    reference="colorchecker", illuminants=("D65",), mean=1.2, max=3.0)


def test_another_chart_under_the_same_light(check_transform, nikon_matrix):
    """BabelColor Average under D65: mean 1.00, max 2.53 — a second ColorChecker measurement
    says little new."""
    table = check_transform(nikon_matrix, direction="camera->xyz", sensor=CAMERA,
                            reference="babelcolor", illuminants=("D65",), mean=1.2, max=3.0)
    print(table)


def test_saturated_patches_and_other_lights(check_transform, nikon_matrix):
    """What the ColorChecker hides: narrow-band patches and other lights (no white balance in
    a plain 3×3 matrix). Printed with ``-s``; see docs/testing-plugin.md for the table."""
    table = check_transform(nikon_matrix, direction="camera->xyz", sensor=CAMERA,
                            reference="narrowband", illuminants=("D65", "A", "FL11"))
    print(table.to_markdown(per_patch=False))
    assert table.mean["D65"] < 6.0 and table.max["A"] < 25.0, table


@pytest.mark.xfail(strict=True, raises=AssertionError,
                   reason="the D65 matrix under A: the limit the failure message reports")
def test_the_d65_matrix_is_not_good_enough_under_a(check_transform, nikon_matrix):
    """A limit of max ΔE 3 under A fails (red: 11.2); see the message with --runxfail."""
    check_transform(nikon_matrix, direction="camera->xyz", sensor=CAMERA,
                    reference="babelcolor", illuminants=("A",), max=3.0)
