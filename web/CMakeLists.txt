# web/: the dashboard is static files served by gaga-server from this folder.
# Its npm dependencies (three.js, uPlot; playwright-core for the browser
# tests) are installed from package-lock.json with `npm ci`, and the files the
# page loads are copied into web/vendor/ (scripts/vendor.mjs). Both folders are
# generated (.gitignore). -DGAGA_WEB=OFF skips this (e.g. offline).
option(GAGA_WEB "Install the dashboard's npm dependencies into web/vendor" ON)
find_program(GAGA_NODE node)
find_program(GAGA_NPM npm)
if(GAGA_WEB AND GAGA_NODE AND GAGA_NPM)
  set(vendor_out
    ${CMAKE_CURRENT_SOURCE_DIR}/vendor/three/three.module.js
    ${CMAKE_CURRENT_SOURCE_DIR}/vendor/three/three.core.js
    ${CMAKE_CURRENT_SOURCE_DIR}/vendor/three/addons/controls/OrbitControls.js
    ${CMAKE_CURRENT_SOURCE_DIR}/vendor/uplot/uPlot.esm.js
    ${CMAKE_CURRENT_SOURCE_DIR}/vendor/uplot/uPlot.min.css)
  add_custom_command(
    OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/npm_ci.stamp ${vendor_out}
    COMMAND ${GAGA_NPM} ci --no-audit --no-fund --loglevel=error
    COMMAND ${GAGA_NODE} scripts/vendor.mjs
    COMMAND ${CMAKE_COMMAND} -E touch ${CMAKE_CURRENT_BINARY_DIR}/npm_ci.stamp
    WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}
    DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/package.json ${CMAKE_CURRENT_SOURCE_DIR}/package-lock.json
            ${CMAKE_CURRENT_SOURCE_DIR}/scripts/vendor.mjs
    COMMENT "web: npm ci, then three.js and uPlot into web/vendor/"
    VERBATIM)
  add_custom_target(web_vendor ALL DEPENDS ${CMAKE_CURRENT_BINARY_DIR}/npm_ci.stamp ${vendor_out})
elseif(GAGA_WEB)
  message(STATUS "web: node or npm not found: web/vendor/ is not installed and the browser tests skip")
endif()
