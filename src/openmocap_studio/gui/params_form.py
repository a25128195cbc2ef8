"""Form rows built from a ``Params`` dataclass's option fields (no GUI code per field).

The fields made with ``pipeline.param_fields.option`` (metadata ``"cli"``) become
rows of a QFormLayout: the label, unit, bounds and decimals come from their
metadata, the tooltip from the class's "Attributes:" docstring, the starting
value from the field's default; the command line builds its options from the
same fields (commands/params_options.py), so the two cannot drift. Used by the
calibration dialog's tabs (pipeline/calibration/params.py).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable
from typing import Any

from PySide6.QtWidgets import (
    QCheckBox,
    QComboBox,
    QDoubleSpinBox,
    QFormLayout,
    QLineEdit,
    QSpinBox,
    QWidget,
)

from openmocap_studio.errors import InputError
from openmocap_studio.pipeline.param_fields import (
    choices,
    field_docs,
    field_text,
    field_types,
    option_fields,
    parse_field,
    value_kind,
)

#: Spin box bounds of a field whose metadata gives none.
INT_BOUNDS = (-(2**31), 2**31 - 1)
FLOAT_BOUNDS = (-1e9, 1e9)


class ParamsFields:
    """The editors of ``params_cls``'s option fields, added as rows of ``form``.

    Attributes:
        params_cls: the dataclass.
        editors: ``{field: widget}``: QSpinBox (int), QDoubleSpinBox (float),
            QCheckBox (bool), QComboBox (a Literal's choices) or QLineEdit (text,
            and values written as text through the field's ``"parse"``).
    """

    def __init__(self, form: QFormLayout, params_cls: type, *, skip: Iterable[str] = ()) -> None:
        self.params_cls = params_cls
        self.editors: dict[str, QWidget] = {}
        skipped = set(skip)
        self._fields = {f.name: f for f in option_fields(params_cls) if f.name not in skipped}
        docs, types = field_docs(params_cls), field_types(params_cls)
        for name, f in self._fields.items():
            editor = _editor(f, types.get(name))
            if name in docs:
                editor.setToolTip(docs[name])
            self.editors[name] = editor
            label = "" if isinstance(editor, QCheckBox) else f.metadata.get("label", name)
            form.addRow(label, editor)

    def label(self, name: str) -> str:
        """Field ``name``'s label (for messages)."""
        return self._fields[name].metadata.get("label", name)

    def values(self) -> dict[str, Any]:
        """``{field: value}`` as the editors show them; InputError naming the label of
        a text field that does not parse."""
        types = field_types(self.params_cls)
        out: dict[str, Any] = {}
        for name, editor in self.editors.items():
            if isinstance(editor, QCheckBox):
                out[name] = editor.isChecked()
            elif isinstance(editor, QComboBox):
                out[name] = choices(types.get(name))[editor.currentIndex()]
            elif isinstance(editor, QLineEdit):
                try:
                    out[name] = parse_field(self._fields[name], types.get(name), editor.text())
                except InputError as exc:
                    raise InputError(exc.problem, self.label(name)) from None
                except ValueError as exc:
                    raise InputError(str(exc), self.label(name)) from None
            else:
                out[name] = editor.value()
        return out

    def params(self, **others: Any) -> Any:
        """A ``params_cls`` of the shown values (and ``others``), checked by the class;
        its InputError names the field's label."""
        try:
            return self.params_cls(**self.values(), **others)
        except InputError as exc:
            if exc.source in self._fields:
                raise InputError(exc.problem, self.label(exc.source)) from None
            raise

    def overrides(self) -> dict[str, Any]:
        """``{field: value}`` of the shown fields as :meth:`params` checked them."""
        params = self.params()
        return {name: getattr(params, name) for name in self.editors}

    def show(self, params: Any) -> None:
        """Set the editors to ``params``' values."""
        for name, editor in self.editors.items():
            _set(editor, self._fields[name], getattr(params, name))


def _editor(f: dataclasses.Field, kind: Any) -> QWidget:
    """The widget for field ``f`` of type ``kind``, showing its default."""
    meta = f.metadata
    scalar = value_kind(kind)
    if choices(kind):
        editor: QWidget = QComboBox()
        editor.addItems([str(c) for c in choices(kind)])
    elif scalar is bool:
        editor = QCheckBox(meta.get("label", f.name))
    elif scalar is int and "parse" not in meta:
        editor = QSpinBox()
        editor.setRange(*(int(v) for v in meta.get("bounds", INT_BOUNDS)))
    elif scalar is float and "parse" not in meta:
        editor = QDoubleSpinBox()
        editor.setDecimals(int(meta.get("decimals", 2)))
        editor.setRange(*(float(v) for v in meta.get("bounds", FLOAT_BOUNDS)))
    else:
        editor = QLineEdit()
    if "unit" in meta and isinstance(editor, QSpinBox | QDoubleSpinBox):
        editor.setSuffix(f" {meta['unit']}")
    _set(editor, f, f.default)
    return editor


def _set(editor: QWidget, f: dataclasses.Field, value: Any) -> None:
    if isinstance(editor, QCheckBox):
        editor.setChecked(bool(value))
    elif isinstance(editor, QComboBox):
        editor.setCurrentText(str(value))
    elif isinstance(editor, QLineEdit):
        editor.setText(field_text(f, value))
    else:
        editor.setValue(value)
