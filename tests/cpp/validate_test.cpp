#include "common/validate.hpp"

#include <gtest/gtest.h>

#include <cstddef>
#include <limits>

#include "expect_invalid.hpp"
#include "forcemap/interpolation.hpp"
#include "forcemap/mean_shift.hpp"

namespace {

using rmis::format_number;
using rmis::test::expect_throws_naming;

TEST(FormatNumber, DoublesUseShortestSixDigitForm) {
  EXPECT_EQ(format_number(1e-9), "1e-09");  // std::to_string gives "0.000000"
  EXPECT_EQ(format_number(0.001), "0.001");
  EXPECT_EQ(format_number(2.5), "2.5");
  EXPECT_EQ(format_number(-3.0), "-3");
  EXPECT_EQ(format_number(std::numeric_limits<double>::infinity()), "inf");
  EXPECT_EQ(format_number(1e300), "1e+300");
}

TEST(FormatNumber, IntegersAreExactWhateverTheirType) {
  EXPECT_EQ(format_number(0), "0");
  EXPECT_EQ(format_number(-7), "-7");
  EXPECT_EQ(format_number(Eigen::Index{123456789012}), "123456789012");
  EXPECT_EQ(format_number(std::size_t{18446744073709551615u}), "18446744073709551615");
  EXPECT_EQ(format_number(3u), "3");
}

TEST(Invalid, MessagesAreNameColonProblem) {
  try {
    rmis::invalid("radius", "must be > 0");
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_STREQ(e.what(), "radius: must be > 0");
  }
}

TEST(Require, ChecksNameTheArgumentAndShowTheValue) {
  Eigen::MatrixXd a = Eigen::MatrixXd::Zero(2, 3);
  rmis::require_finite(a, "a");
  a(1, 2) = NAN;
  expect_throws_naming([&] { rmis::require_finite(a, "a"); },
                       "a: contains a non-finite value (NaN or inf) at row 1, column 2");
  rmis::require_positive_finite(1e-300, "h");
  expect_throws_naming([] { rmis::require_positive_finite(-1e-9, "h"); },
                       "h: must be a positive finite number, got -1e-09");
  rmis::require_non_negative_finite(0.0, "tol");
  expect_throws_naming([] { rmis::require_non_negative_finite(NAN, "tol"); },
                       "tol: must be a finite number >= 0, got nan");
  rmis::require_at_least(1, 1, "k");
  expect_throws_naming([] { rmis::require_at_least(0, 1, "k"); }, "k: must be >= 1, got 0");
}

enum class Colour { Red, Green };
constexpr rmis::EnumName<Colour> kColours[] = {{Colour::Red, "red"}, {Colour::Green, "green"}};

TEST(Enums, ParseAndCheckAgainstTheOneNameTable) {
  EXPECT_EQ(rmis::enum_names(kColours), "'red', 'green'");
  EXPECT_EQ(rmis::parse_enum(kColours, "green", "colour"), Colour::Green);
  expect_throws_naming([] { rmis::parse_enum(kColours, "blue", "colour"); },
                       "colour: must be one of 'red', 'green', got 'blue'");
  rmis::require_enum(Colour::Red, kColours, "colour");
  expect_throws_naming([] { rmis::require_enum(static_cast<Colour>(4), kColours, "colour"); },
                       "colour: must be one of 'red', 'green', got the value 4");
}

// The forcemap tables (the bound enums' members come from them) parse their own names.
TEST(Enums, ForcemapTablesParseTheirNames) {
  using rmis::forcemap::InterpolationMethod;
  using rmis::forcemap::MeanShiftKernel;
  EXPECT_EQ(rmis::parse_enum(rmis::forcemap::kInterpolationMethods, "mls", "method"),
            InterpolationMethod::Mls);
  expect_throws_naming(
      [] { rmis::parse_enum(rmis::forcemap::kInterpolationMethods, "cubic", "method"); },
      "method: must be one of 'linear', 'mls', got 'cubic'");
  EXPECT_EQ(rmis::parse_enum(rmis::forcemap::kMeanShiftKernels, "gaussian", "kernel"),
            MeanShiftKernel::Gaussian);
  EXPECT_EQ(rmis::parse_enum(rmis::forcemap::kMeanShiftKernels, "flat", "kernel"),
            MeanShiftKernel::Flat);
  expect_throws_naming(
      [] { rmis::parse_enum(rmis::forcemap::kMeanShiftKernels, "epanechnikov", "kernel"); },
      "kernel: must be one of 'gaussian', 'flat', got 'epanechnikov'");
}

}  // namespace
