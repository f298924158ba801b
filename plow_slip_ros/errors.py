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
"""Exception hierarchy of plow_slip_ros: one base; subclasses build their message from data."""


def printable(text: object) -> str:
    """``text`` with its control characters (newlines, tabs, ...) escaped: one line."""
    text = str(text)
    if text.isprintable():
        return text
    return ''.join(c if c.isprintable() else c.encode('unicode_escape').decode('ascii')
                   for c in text)


class PlowSlipError(Exception):
    """Base of every error this package raises on purpose.

    A subclass whose constructor takes other arguments than the message keeps them in
    ``_init_args``, so that the error pickles (a worker process raises it to its parent).
    """

    _init_args: tuple = ()

    def __reduce__(self):
        """Pickle by the constructor's arguments (``_init_args``, else ``args``)."""
        return type(self), self._init_args or self.args


class ParameterError(PlowSlipError, ValueError):
    """A parameter is unknown, of the wrong type or out of its allowed range."""

    def __init__(self, name: str, reason: str) -> None:
        """Keep the parameter name and the reason."""
        self.name = name
        self.reason = reason
        self._init_args = (name, reason)
        super().__init__(f'parameter {printable(name)}: {printable(reason)}')


class ConfigFileError(PlowSlipError, ValueError):
    """A configuration file is missing or malformed."""

    def __init__(self, path: str, reason: str) -> None:
        """Keep the path and the reason."""
        self.path = str(path)
        self.reason = reason
        self._init_args = (path, reason)
        super().__init__(f'config file {printable(path)}: {printable(reason)}')


class InputError(PlowSlipError, ValueError):
    """A load, a message or a command-line value cannot be used."""


class BagError(PlowSlipError):
    """A bag cannot be read or written."""

    def __init__(self, path: str, reason: str) -> None:
        """Keep the path and the reason."""
        self.path = str(path)
        self.reason = reason
        self._init_args = (path, reason)
        super().__init__(f'bag {printable(path)}: {printable(reason)}')
