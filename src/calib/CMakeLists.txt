# The calibration's data types (plans, observations, points): apart from the estimators so that
# the file formats and the fuzz targets that read them do not build Ceres's code.
add_library(fogcal_calib_types observations.cpp)
fogcal_include_dirs(fogcal_calib_types)
target_link_libraries(fogcal_calib_types PUBLIC fogcal_model)

add_library(fogcal_calib closed_form.cpp error_prediction.cpp full_fit.cpp full_fit_ceres.cpp
            full_fit_diagnostics.cpp verification.cpp
            allan.cpp allan_fit.cpp allan_covariance.cpp allan_noise_id.cpp allan_psd.cpp)
fogcal_include_dirs(fogcal_calib)
target_link_libraries(fogcal_calib PUBLIC fogcal_calib_types fogcal_model PRIVATE Ceres::ceres)
