"""ament_python build script for road_id.

Two install routes lay the package out the way ``ros2 run`` expects
(``<prefix>/lib/road_id/<executable>`` and the ament index marker):

* ``colcon build``: setup.cfg sends the console scripts to ``lib/road_id``;
* ``pip install .`` (the Makefile's venv): the launchers in ``scripts/`` are
  installed as data files under ``<venv>/lib/road_id`` and the console scripts
  land in ``<venv>/bin`` as usual.
"""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "road_id"
NODES = ["vehicle_simulator", "road_identifier", "bag_recorder", "bag_player"]

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=["road_id", "road_id.*", "msg_adapters", "msg_adapters.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml")),
        (f"share/{PACKAGE}/config/vehicles", glob("config/vehicles/*.yaml")),
        (f"share/{PACKAGE}/config/routes", glob("config/routes/*.geojson")),
        (f"share/{PACKAGE}/launch", glob("launch/*.launch.py")),
        (f"lib/{PACKAGE}", [f"scripts/{name}" for name in NODES]),
    ],
    install_requires=["setuptools", "numpy", "scipy", "PyYAML", "rosbags", "mcap",
                      "mcap-ros2-support", "tqdm", "matplotlib", "dask[distributed]", "duckdb",
                      "folium", "shapely", "pyarrow", "django-js-lib-leaflet"],
    zip_safe=True,
    maintainer="road_id developers",
    maintainer_email="road-id@example.com",
    description="Road-profile identification from vehicle body vibration, as ROS 2 nodes.",
    license="Apache-2.0",
    python_requires=">=3.11",
    entry_points={
        "console_scripts": [
            "road-id = road_id.cli:main",
            *[f"{name} = road_id.nodes.{name}:main" for name in NODES],
        ],
    },
)
