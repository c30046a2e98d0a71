"""setuptools' package list, found rather than written by hand (everything else is in
pyproject.toml). ``wrappers/`` and ``pretrained/`` live at the top of the repository and install
as ``lidar_nav_envs.wrappers`` and ``lidar_nav_envs.pretrained`` (``package-dir`` in
pyproject.toml); their subpackages, if any, come along."""

from setuptools import find_packages, setup

MAPPED = {"lidar_nav_envs.wrappers": "wrappers", "lidar_nav_envs.pretrained": "pretrained"}


def packages() -> list[str]:
    found = find_packages(include=["lidar_nav_envs", "lidar_nav_envs.*"])
    for name, folder in MAPPED.items():
        found += [name, *(f"{name}.{sub}" for sub in find_packages(folder))]
    return sorted(found)


setup(packages=packages())
