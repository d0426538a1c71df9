"""The command line's errors as a user meets them."""

from __future__ import annotations

import pytest

from adaptmpc.experiments.cli import main


def one_line_error(capsys, argv, message):
    """main(argv) ends with status 2 and one error line containing message."""
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    err = capsys.readouterr().err
    assert exit_info.value.code == 2, err
    assert message in err, err
    assert "Traceback" not in err
    return err
