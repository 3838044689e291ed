"""Setup script of the slosh_common package."""

from setuptools import find_packages, setup

package_name = 'slosh_common'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='slosh maintainers',
    maintainer_email='slosh@example.com',
    description=(
        'Node plumbing shared by the slosh nodes (parameter specs, QoS, main loop) and the '
        'runtime for running them (process supervision, ROS session, lifecycle, readiness).'
    ),
    license='Apache-2.0',
    tests_require=['pytest'],
)
