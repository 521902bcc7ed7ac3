#pragma once
// __repr__ of bound structs, "Name(field=value, ...)" over the class's properties in the order
// they were bound: one helper, so every options and result type reads the same and a field
// added to a binding shows without touching its repr. Arrays show as their shape and dtype
// (a result's labels run to millions), enum values as "Enum.member".
#include <pybind11/pybind11.h>

#include <string>

namespace rmis::bindings {

inline std::string fields_repr(pybind11::handle self) {
  namespace py = pybind11;
  const py::handle type = py::type::handle_of(self);
  const py::handle property = reinterpret_cast<PyObject*>(&PyProperty_Type);
  std::string out = type.attr("__name__").cast<std::string>() + "(";
  bool first = true;
  for (const py::handle item : type.attr("__dict__").attr("items")()) {
    const auto key = item[py::int_(0)].cast<std::string>();
    if (!py::isinstance(item[py::int_(1)], property) || key.rfind("__", 0) == 0) continue;
    const py::object value = self.attr(key.c_str());
    std::string text;
    if (py::hasattr(value, "shape") && py::hasattr(value, "dtype"))
      text = "array(shape=" + py::str(value.attr("shape")).cast<std::string>() +
             ", dtype=" + py::str(value.attr("dtype")).cast<std::string>() + ")";
    else if (py::hasattr(py::type::handle_of(value), "__members__"))
      text = py::str(value).cast<std::string>();
    else
      text = py::repr(value).cast<std::string>();
    out += (first ? "" : ", ") + key + "=" + text;
    first = false;
  }
  return out + ")";
}

}  // namespace rmis::bindings
