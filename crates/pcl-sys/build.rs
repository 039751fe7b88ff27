//! Compiles the C++17 shim against Debian's libpcl when the `pcl` feature is on.

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-changed=cpp/sgpcl.cpp");
    #[cfg(feature = "pcl")]
    build_shim();
}

#[cfg(feature = "pcl")]
fn build_shim() {
    let modules = [
        "pcl_filters",
        "pcl_segmentation",
        "pcl_search",
        "pcl_kdtree",
        "pcl_common",
        "pcl_io",
    ];
    let mut build = cc::Build::new();
    build
        .cpp(true)
        .std("c++17")
        .file("cpp/sgpcl.cpp")
        .warnings(false)
        .opt_level(2);
    for module in modules {
        let library = pkg_config::Config::new()
            .cargo_metadata(true)
            .probe(module)
            .unwrap_or_else(|e| {
                panic!(
                    "pcl-sys: pkg-config cannot find {module} ({e}). Install libpcl-dev \
                 (scripts/install-system-deps.sh) or build without the `pcl` feature."
                )
            });
        for include in library.include_paths {
            build.include(include);
        }
    }
    build.compile("sgpcl");
}
