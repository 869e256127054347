"""Shared fixtures: small, fast env configurations for the tests."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import pytest  # noqa: E402

import envs  # noqa: E402

ENV_IDS = list(envs.ENV_IDS)
SMALL = {"image_size": 32}


@pytest.fixture(params=ENV_IDS)
def env_id(request):
    return request.param


@pytest.fixture(params=["state", "pixels"])
def obs_mode(request):
    return request.param
