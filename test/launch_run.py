"""Run a launch file through ``launch.LaunchService`` as ``ros2 launch`` does (ros2launch).

    python test/launch_run.py FILE [name:=value ...]

ros2launch's ``launch_a_launch_file`` builds the same description: the file included with the
``name:=value`` pairs as launch arguments, run by a LaunchService given the same argv. The
exit code is the service's (1 when an action raised: "Caught exception in launch").
"""
import sys

from launch import LaunchDescription, LaunchService
from launch.actions import IncludeLaunchDescription
from launch.launch_description_sources import AnyLaunchDescriptionSource


def main(argv: list[str]) -> int:
    """Launch ``argv[1]`` with the launch arguments ``argv[2:]``; the service's exit code."""
    path, arguments = argv[1], argv[2:]
    pairs = [tuple(a.split(':=', 1)) for a in arguments]
    service = LaunchService(argv=arguments, noninteractive=True)
    service.include_launch_description(LaunchDescription([IncludeLaunchDescription(
        AnyLaunchDescriptionSource(path), launch_arguments=pairs)]))
    return service.run()


if __name__ == '__main__':
    sys.exit(main(sys.argv))
