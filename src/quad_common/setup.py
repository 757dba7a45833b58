from setuptools import find_packages, setup

package_name = 'quad_common'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='quad-vision maintainers',
    maintainer_email='maintainers@quad-vision.invalid',
    description='Rotations, parameter tables and node plumbing shared by the quad-vision '
                'packages.',
    license='Apache-2.0',
    tests_require=['pytest'],
)
