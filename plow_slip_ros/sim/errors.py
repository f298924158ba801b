# Copyright 2026 plow_slip_ros maintainers
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.
"""Errors of the plant simulator.

Every error derives from :class:`SimError`, itself a :class:`~plow_slip_ros.errors.PlowSlipError`
(the package's single base; that module imports nothing of the slip model). Input errors are
also :class:`ValueError` and the refusal to overwrite a bag is also :class:`FileExistsError`.
"""
from __future__ import annotations

from collections.abc import Iterable

from plow_slip_ros.errors import PlowSlipError


class SimError(PlowSlipError):
    """Base class of every error raised by :mod:`plow_slip_ros.sim`."""


class SimParameterError(SimError, ValueError):
    """A simulator parameter is out of its physical range."""


class UnknownScenarioError(SimError, ValueError):
    """The scenario name is not one of the known scenarios.

    Args:
        name: The name that was asked for.
        known: The known scenario names.
    """

    def __init__(self, name: str, known: Iterable[str]) -> None:
        """Build the one-line message from the name and the known names."""
        self.name = name
        self.known = tuple(sorted(known))
        self._init_args = (name, self.known)
        super().__init__(
            f'unknown scenario {name!r}; known scenarios: {", ".join(self.known)}')


class BagExistsError(SimError, FileExistsError):
    """The output bag folder exists already; bags are never overwritten.

    Args:
        path: The existing path.
    """

    def __init__(self, path: object) -> None:
        """Build the message from the path."""
        self.path = path
        self._init_args = (path,)
        super().__init__(f'bag output {path} exists already, not overwriting')
