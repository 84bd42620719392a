#pragma once
// The six calibration positions: which body axis points up.

#include <Eigen/Core>
#include <optional>
#include <string>
#include <string_view>

namespace fogcal::model {

enum class UpAxis { PlusX, PlusY, PlusZ, MinusX, MinusY, MinusZ };

/// The body axis that points up, as a unit vector in the body frame.
Eigen::Vector3d up_vector(UpAxis up);
/// "+X", "-Z", ...
std::string to_string(UpAxis up);
std::optional<UpAxis> parse_up_axis(std::string_view text);
/// Index 0..2 of the axis and its sign (+1 up, −1 down for the body's positive axis).
int axis_index(UpAxis up);
int axis_sign(UpAxis up);

}  // namespace fogcal::model
