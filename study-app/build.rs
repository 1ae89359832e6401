//! Tells the browser test whether Debian's Chromium and its WebDriver are here (the test is
//! ignored, saying why, where they are not; CI installs them).

fn main() {
    println!("cargo::rustc-check-cfg=cfg(chromium)");
    println!("cargo::rerun-if-changed=build.rs");
    for path in ["/usr/bin/chromium", "/usr/bin/chromedriver"] {
        println!("cargo::rerun-if-changed={path}");
    }
    if std::path::Path::new("/usr/bin/chromium").is_file()
        && std::path::Path::new("/usr/bin/chromedriver").is_file()
    {
        println!("cargo::rustc-cfg=chromium");
    }
}
