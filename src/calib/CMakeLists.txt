add_library(fogcal_calib observations.cpp closed_form.cpp error_prediction.cpp full_fit.cpp full_fit_ceres.cpp
            full_fit_diagnostics.cpp temperature_fit.cpp verification.cpp
            allan.cpp allan_fit.cpp allan_covariance.cpp allan_noise_id.cpp allan_psd.cpp)
fogcal_include_dirs(fogcal_calib)
target_link_libraries(fogcal_calib PUBLIC fogcal_model PRIVATE Ceres::ceres)
