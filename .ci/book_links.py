#!/usr/bin/env python3
"""Every relative link and anchor of the built book (target/book) resolves: the ids mdBook gave
the headings, checked after the build (tests/doc_links.rs checks the Markdown before it)."""
import re, sys, os, html
root = sys.argv[1]
ids = {}; links = []
for d, _, fs in os.walk(root):
    for f in fs:
        if not f.endswith('.html'): continue
        p = os.path.normpath(os.path.join(d, f)); t = open(p, encoding='utf-8').read()
        ids[p] = set(re.findall(r'\sid="([^"]+)"', t))
        # only links inside the page's main content
        main = t.split('<main>',1)[-1].split('</main>',1)[0]
        for h in re.findall(r'href="([^"]+)"', main):
            links.append((p, html.unescape(h)))
bad = 0
for p, h in links:
    if '://' in h or h.startswith('mailto:'): continue
    f, _, a = h.partition('#')
    tgt = p if not f else os.path.normpath(os.path.join(os.path.dirname(p), f))
    if not os.path.exists(tgt):
        print(f"{p}: {h}: no file {tgt}"); bad += 1; continue
    if a and tgt.endswith('.html') and a not in ids.get(tgt, set()):
        print(f"{p}: {h}: no id #{a}"); bad += 1
print(f"{len(links)} links in the built book, {bad} broken")
sys.exit(1 if bad else 0)
