import glob

from setuptools import find_packages, setup

package_name = 'quad_mavlink_bridge'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob.glob('config/*')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='quad-vision maintainers',
    maintainer_email='maintainers@quad-vision.invalid',
    description='pymavlink bridge between the ROS graph and ArduPilot.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'arm = quad_mavlink_bridge.arm:main',
            'bridge_node = quad_mavlink_bridge.bridge_node:main',
            'fake_autopilot = quad_mavlink_bridge.fake_autopilot:main',
        ],
    },
)
