"""The app's questions: a message box whose buttons are named answers."""

from __future__ import annotations

from PySide6 import QtWidgets

ButtonRole = QtWidgets.QMessageBox.ButtonRole


def ask(parent: QtWidgets.QWidget | None, title: str, text: str, informative: str,
        answers: list[tuple[str, ButtonRole, str]], *, default: str, cancel: str = "cancel") -> str:
    """Ask ``text`` in a modal box with a button per answer ``(label, role, answer)`` and
    a Cancel button; returns the answer clicked (``cancel`` for Cancel, Escape or a
    closed box).  ``default`` is the answer Enter gives."""
    box = QtWidgets.QMessageBox(QtWidgets.QMessageBox.Icon.Question, title, text, parent=parent)
    box.setInformativeText(informative)
    buttons = {box.addButton(label, role): answer for label, role, answer in answers}
    cancel_button = box.addButton(QtWidgets.QMessageBox.StandardButton.Cancel)
    buttons[cancel_button] = cancel
    box.setDefaultButton(next((b for b, a in buttons.items() if a == default), cancel_button))
    box.setEscapeButton(cancel_button)
    box.exec()
    answer = buttons.get(box.clickedButton(), cancel)
    box.deleteLater()
    return answer
