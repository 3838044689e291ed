"""Setup script of the slosh_testing package."""

from setuptools import find_packages, setup

package_name = 'slosh_testing'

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
        'Test-only code of slosh: the pytest plugin with its fixtures, on slosh_common.'
    ),
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        # Loaded by pytest wherever this package is installed (like launch_testing's plugin).
        'pytest11': ['slosh_testing = slosh_testing.pytest_plugin'],
    },
)
