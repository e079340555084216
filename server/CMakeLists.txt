# iso::server — the service: dataset registry, render scheduler, JPEG encoder, metrics and the HTTP/WebSocket
# front. Only http_server.cpp includes Beast (a Beast translation unit costs ~45 s and 1.5 GB to compile).
find_package(Boost 1.81 REQUIRED CONFIG COMPONENTS headers)
find_package(spdlog REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(TURBOJPEG REQUIRED IMPORTED_TARGET libturbojpeg)

add_library(iso_server_core STATIC
  src/admission.cpp
  src/auth_throttle.cpp
  src/browser_guard.cpp
  src/client_address.cpp
  src/config.cpp
  src/dataset_registry.cpp
  src/jpeg_encoder.cpp
  src/logging.cpp
  src/metrics.cpp
  src/pacing.cpp
  src/scheduler.cpp
  src/scheduler_render.cpp
  src/service.cpp
  src/service_access.cpp
  src/service_http.cpp
  src/service_upload.cpp
  src/static_files.cpp
  src/ws_session.cpp)
add_library(iso::server_core ALIAS iso_server_core)
target_include_directories(iso_server_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(iso_server_core
  PUBLIC iso::renderer iso::proto
  PRIVATE iso::cuda spdlog::spdlog nlohmann_json::nlohmann_json PkgConfig::TURBOJPEG)
target_compile_definitions(iso_server_core PRIVATE
  ISOWAVE_VERSION="${PROJECT_VERSION}" ISOWAVE_WEB_ROOT="${PROJECT_SOURCE_DIR}/web")
iso_set_warnings(iso_server_core)
iso_enable_sanitizers(iso_server_core)

add_library(iso_server STATIC src/http_server.cpp)
add_library(iso::server ALIAS iso_server)
target_include_directories(iso_server PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(iso_server PUBLIC iso::server_core PRIVATE Boost::headers spdlog::spdlog)
# Beast alone: one TU, no unity builds, asio's own threads.
target_compile_definitions(iso_server PRIVATE BOOST_ASIO_NO_DEPRECATED)
iso_set_warnings(iso_server)
# GCC 12 reports -Wnull-dereference inside asio's inlined scheduler and strand code, not in ours.
target_compile_options(iso_server PRIVATE -Wno-null-dereference)
iso_enable_sanitizers(iso_server)
