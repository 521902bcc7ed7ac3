#pragma once
// Boundary checks shared by every kernel, and the one place that words their messages. They
// throw std::invalid_argument (a ValueError in Python) whose message is "<name>: <problem>", so
// the user knows what to fix. Numbers in messages go through format_number, never
// std::to_string: that prints a bandwidth of 1e-9 as "0.000000".
#include <Eigen/Core>
#include <cmath>
#include <cstddef>
#include <cstdio>
#include <stdexcept>
#include <string>
#include <type_traits>

namespace rmis {

using RowMatrixX = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using Points2 = Eigen::Matrix<double, Eigen::Dynamic, 2, Eigen::RowMajor>;
using Points3 = Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>;

// %g: six significant digits, exponent when needed ("1e-09", "0.001", "inf", "nan").
inline std::string format_number(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%g", v);
  return buf;
}

// Integers exactly, whatever their type (int, Eigen::Index, std::size_t, unsigned...).
template <class T, std::enable_if_t<std::is_integral_v<T> && !std::is_same_v<T, bool>, int> = 0>
std::string format_number(T v) {
  char buf[32];
  if constexpr (std::is_signed_v<T>)
    std::snprintf(buf, sizeof buf, "%lld", static_cast<long long>(v));
  else
    std::snprintf(buf, sizeof buf, "%llu", static_cast<unsigned long long>(v));
  return buf;
}

[[noreturn]] inline void invalid(const std::string& name, const std::string& what) {
  throw std::invalid_argument(name + ": " + what);
}

template <class Derived>
void require_finite(const Eigen::DenseBase<Derived>& a, const std::string& name) {
  for (Eigen::Index i = 0; i < a.rows(); ++i)
    for (Eigen::Index j = 0; j < a.cols(); ++j)
      if (!std::isfinite(a(i, j)))
        invalid(name, "contains a non-finite value (NaN or inf) at row " + format_number(i) +
                          ", column " + format_number(j));
}

inline void require_positive_finite(double v, const std::string& name) {
  if (!std::isfinite(v) || !(v > 0.0))
    invalid(name, "must be a positive finite number, got " + format_number(v));
}

inline void require_non_negative_finite(double v, const std::string& name) {
  if (!std::isfinite(v) || !(v >= 0.0))
    invalid(name, "must be a finite number >= 0, got " + format_number(v));
}

// An enum's names as the bindings and option strings spell them: one table per enum, from which
// parsing, checking and the Python enum's members all come.
template <class E>
struct EnumName {
  E value;
  const char* name;
};

// "'linear', 'mls'": the table's names, quoted, in its order.
template <class E, std::size_t N>
std::string enum_names(const EnumName<E> (&table)[N]) {
  std::string out;
  for (const auto& e : table) out += (out.empty() ? "'" : ", '") + std::string(e.name) + "'";
  return out;
}

template <class E, std::size_t N>
E parse_enum(const EnumName<E> (&table)[N], const std::string& text, const std::string& name) {
  for (const auto& e : table)
    if (text == e.name) return e.value;
  invalid(name, "must be one of " + enum_names(table) + ", got '" + text + "'");
}

// For values cast from integers (a C caller, a corrupt option struct).
template <class E, std::size_t N>
void require_enum(E value, const EnumName<E> (&table)[N], const std::string& name) {
  for (const auto& e : table)
    if (value == e.value) return;
  invalid(name, "must be one of " + enum_names(table) + ", got the value " +
                    format_number(static_cast<long long>(value)));
}

inline void require_at_least(long long v, long long minimum, const std::string& name) {
  if (v < minimum)
    invalid(name, "must be >= " + format_number(minimum) + ", got " + format_number(v));
}

}  // namespace rmis
