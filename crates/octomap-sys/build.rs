//! Compiles the C++ shim against Debian's liboctomap, with flags from `pkg-config octomap`.

fn main() {
    println!("cargo:rerun-if-changed=shim/octomap_shim.cpp");
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-env-changed=DOCS_RS");
    // docs.rs has no liboctomap; documentation needs no native code (nothing is linked).
    if std::env::var_os("DOCS_RS").is_some() {
        return;
    }
    let library = match pkg_config::Config::new()
        .atleast_version("1.9")
        .cargo_metadata(false)
        .probe("octomap")
    {
        Ok(library) => library,
        Err(e) => panic!(
            "octomap-sys needs liboctomap >= 1.9 found through `pkg-config octomap` \
             (Debian: liboctomap-dev; run scripts/install-system-deps.sh): {e}"
        ),
    };
    let mut build = cc::Build::new();
    build
        .cpp(true)
        .std("c++14")
        .file("shim/octomap_shim.cpp")
        .warnings(false);
    for include in &library.include_paths {
        build.include(include);
    }
    build.compile("octomap_shim");
    // Link after the static shim so that the shim's references resolve (-loctomap -loctomath).
    for path in &library.link_paths {
        println!("cargo:rustc-link-search=native={}", path.display());
    }
    for lib in &library.libs {
        println!("cargo:rustc-link-lib={lib}");
    }
}
