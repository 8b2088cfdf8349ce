//! The report as a reader sees it: `damper-host report` pages of a simulate run, a degraded
//! real-time run and a tune run, rendered by headless Chromium (Debian's `chromium`, installed
//! by scripts/install-test-deps; `CHROMIUM=path` for another). Each page must show what it
//! promises (the verdict, labelled metrics, the configuration, a UTC date, the traffic by DBC
//! name, the recommendation, links that resolve), no element may stick out of the page, and
//! the page's own script must run to its end without an error. A page built to fail (a wide
//! element, a script that throws) must fail the same checks. Run in its own stage of
//! scripts/test-all (it needs the browser); never skipped: without Chromium it fails.

mod support;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use support::{damper_host, DEGRADED_RUN};

/// Runs `args` and requires success.
fn run_ok(args: &[&str]) -> Output {
    let output = damper_host(args);
    assert!(
        output.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    output
}

/// Installed before the page's own script: collects every uncaught error.
const ERROR_CATCHER: &str = "<script>window.__errors=[];addEventListener('error',\
    e=>window.__errors.push(String(e.message)));</script>";

/// Runs after the page has loaded: what it shows, what sticks out, and the errors, as JSON in a
/// `<pre id="report-check">` the dumped DOM carries back.
const CHECKER: &str = r#"<script>addEventListener('load',()=>{
const width=document.documentElement.clientWidth;
const overflowing=[];
for(const e of document.body.querySelectorAll('*')){
  const r=e.getBoundingClientRect();
  const wide=e.scrollWidth>e.clientWidth+1&&getComputedStyle(e).overflowX!=='visible';
  if(r.right>width+1||wide){overflowing.push(e.tagName+(e.id?'#'+e.id:'')+' right '+Math.round(r.right)+' of '+width);}
}
const result={text:document.body.innerText,errors:window.__errors,overflowing:overflowing,
  pageScrolls:document.documentElement.scrollWidth>width+1,
  scriptRan:document.body.dataset.scriptRan||'',
  links:[...document.querySelectorAll('a[href]')].map(a=>a.getAttribute('href')),
  images:[...document.images].filter(i=>i.naturalWidth>0).length};
const pre=document.createElement('pre');pre.id='report-check';pre.textContent=JSON.stringify(result);
document.body.appendChild(pre);});</script>"#;

/// What the checker found on one page.
#[derive(Debug, serde::Deserialize)]
#[serde(rename_all = "camelCase")]
struct Seen {
    text: String,
    errors: Vec<String>,
    overflowing: Vec<String>,
    page_scrolls: bool,
    script_ran: String,
    links: Vec<String>,
    images: usize,
}

fn chromium() -> String {
    std::env::var("CHROMIUM").unwrap_or_else(|_| "chromium".into())
}

/// `page` with the catcher first in its head and the checker last in its body, rendered by
/// headless Chromium at 1280 px wide; what the checker saw.
fn render(page: &Path, work: &Path) -> Seen {
    let html = std::fs::read_to_string(page).unwrap();
    let html = html
        .replacen("<head>", &format!("<head>{ERROR_CATCHER}"), 1)
        .replacen("</body>", &format!("{CHECKER}</body>"), 1);
    let checked = page.with_extension("checked.html");
    std::fs::write(&checked, html).unwrap();
    let profile = tempfile::tempdir_in(work).unwrap();
    let output = Command::new(chromium())
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--window-size=1280,1000",
            "--dump-dom",
        ])
        .arg(format!("--user-data-dir={}", profile.path().display()))
        .arg(format!("file://{}", checked.display()))
        .output()
        .unwrap_or_else(|e| {
            panic!(
                "{}: {e}; install it with scripts/install-test-deps (Debian's chromium) or set \
                 CHROMIUM",
                chromium()
            )
        });
    assert!(output.status.success(), "chromium failed: {output:?}");
    let dom = String::from_utf8_lossy(&output.stdout);
    let start = dom
        .find("<pre id=\"report-check\">")
        .unwrap_or_else(|| panic!("{}: the checker left no result", page.display()));
    let json = &dom[start + "<pre id=\"report-check\">".len()..];
    let json = &json[..json.find("</pre>").expect("the result ends")];
    let json = json
        .replace("&lt;", "<")
        .replace("&gt;", ">")
        .replace("&quot;", "\"")
        .replace("&amp;", "&");
    serde_json::from_str(&json).unwrap_or_else(|e| panic!("{e}: {json}"))
}

/// The page of `dir`, written by `damper-host report`.
fn report(dir: &Path) -> PathBuf {
    run_ok(&["report", dir.to_str().unwrap()]);
    dir.join("report.html")
}

/// Requires the page to be whole: no error, nothing sticking out, its script run, every image
/// decoded, every link a file of `dir`.
fn assert_sound(name: &str, seen: &Seen, dir: &Path) {
    assert!(
        seen.errors.is_empty(),
        "{name}: script errors {:?}",
        seen.errors
    );
    assert_eq!(
        seen.script_ran, "yes",
        "{name}: the page's script did not finish"
    );
    assert!(
        seen.overflowing.is_empty() && !seen.page_scrolls,
        "{name}: sticking out: {:?}",
        seen.overflowing
    );
    assert!(seen.images > 0, "{name}: no plot shown");
    assert!(!seen.links.is_empty(), "{name}: no data file linked");
    for link in &seen.links {
        assert!(
            dir.join(link).is_file(),
            "{name}: link {link} is not a file of the run"
        );
    }
}

fn assert_shows(name: &str, seen: &Seen, needles: &[&str]) {
    for needle in needles {
        assert!(
            seen.text.contains(needle),
            "{name}: the page does not show {needle:?}:\n{}",
            seen.text
        );
    }
}

#[test]
fn reports_render_whole_and_show_what_they_promise() {
    let work = tempfile::tempdir().unwrap();
    let path = |name: &str| work.path().join(name);
    let sim = path("sim");
    run_ok(&[
        "simulate",
        "--duration",
        "1",
        "--out",
        sim.to_str().unwrap(),
    ]);
    let rt = path("rt");
    run_ok(&[&DEGRADED_RUN[..], &["--out", rt.to_str().unwrap()]].concat());
    let tune = path("tune");
    run_ok(&[
        "tune",
        "--tf",
        "0.5,1,2",
        "--inputs",
        "half-round",
        "--duration",
        "0.5",
        "--out",
        tune.to_str().unwrap(),
    ]);
    let broken = path("broken.html");
    std::fs::write(
        &broken,
        "<!doctype html><html><head></head><body><div style=\"width:3000px\">wide</div>\
         <script>undefinedFunction();</script></body></html>",
    )
    .unwrap();
    let pages = [report(&sim), report(&rt), report(&tune), broken.clone()];
    let seen: Vec<Seen> = std::thread::scope(|s| {
        let handles: Vec<_> = pages
            .iter()
            .map(|p| s.spawn(|| render(p, work.path())))
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    let [sim_seen, rt_seen, tune_seen, broken_seen] = <[Seen; 4]>::try_from(seen).unwrap();

    assert_sound("simulate", &sim_seen, &sim);
    assert_shows(
        "simulate",
        &sim_seen,
        &[
            "Complete",
            "peak C.G. accel |x''|",
            "m/s^2",
            "change, sequential against constant [%]",
            "peak front damper force",
            "peak rear |dZ|",
            "UTC",
            "your time",
            "half-round input",
            "commit",
            "Configuration (params.toml)",
            "tuning_factor",
            "coupling",
            "half-round-sequential.csv",
        ],
    );
    assert!(
        !sim_seen.text.contains("peak_heave_accel_m_s2\t"),
        "raw keys"
    );

    assert_sound("run", &rt_seen, &rt);
    assert_shows(
        "run",
        &rt_seen,
        &[
            "Degraded: constant run: ",
            "late Force frames",
            "Motion_0",
            "Force_1",
            "Heartbeat_0",
            "ParamAck_1",
            "frames/s",
            "Timing",
            "traffic.log",
        ],
    );

    assert_sound("tune", &tune_seen, &tune);
    assert_shows(
        "tune",
        &tune_seen,
        &[
            "Recommended: tuning factor tf =",
            "(recommended)",
            "constant orifice",
            "mean of the criterion",
            "W_k",
        ],
    );

    // The checks can fail: the page built to fail them does.
    assert_eq!(broken_seen.errors.len(), 1, "{:?}", broken_seen.errors);
    assert!(
        broken_seen.page_scrolls || !broken_seen.overflowing.is_empty(),
        "the wide element was not seen"
    );
}
